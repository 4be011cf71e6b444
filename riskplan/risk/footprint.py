"""Footprint polygons in the body frame (x forward, y left), relative to the reference point."""

from __future__ import annotations

import numpy as np

__all__ = ["rectangle_polygon"]

_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


def rectangle_polygon(size: np.ndarray, center_offset: np.ndarray | None = None) -> np.ndarray:
    """Corners of rectangles (counter-clockwise) in the body frame.

    Parameters
    ----------
    size : (..., 2) length and width [m]
    center_offset : (..., 2), optional
        Position of the rectangle's centre relative to the reference point, in the body frame [m].
        For a car referenced at its rear axle this is ``(distance rear axle -> centre, 0)``.

    Returns
    -------
    (..., 4, 2) corners [m], counter-clockwise, relative to the reference point.
    """
    size = np.asarray(size, dtype=np.float64)
    corners = _SIGNS * (0.5 * size)[..., None, :]
    if center_offset is not None:
        corners = corners + np.asarray(center_offset, dtype=np.float64)[..., None, :]
    return corners
