"""Angles, rotations and rectangle footprints (plain numpy, any batch shape)."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi).

    Parameters
    ----------
    angle : array_like, any shape [rad]

    Returns
    -------
    ndarray, same shape [rad]
    """
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def rotation_matrices(heading: np.ndarray) -> np.ndarray:
    """Rotation matrices for headings.

    Parameters
    ----------
    heading : (...) [rad]

    Returns
    -------
    (..., 2, 2) rotation matrices R(heading), columns are the body axes.
    """
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def rectangle_vertices(center_xy: np.ndarray, heading: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Corners of oriented rectangles, counter-clockwise.

    Parameters
    ----------
    center_xy : (..., 2) [m]
    heading : (...) [rad]
    size : (..., 2) length and width [m]

    Returns
    -------
    (..., 4, 2) corners [m], counter-clockwise.
    """
    center_xy = np.asarray(center_xy, dtype=float)
    size = np.asarray(size, dtype=float)
    half = 0.5 * size
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    local = signs * half[..., None, :]  # (..., 4, 2)
    rot = rotation_matrices(np.asarray(heading, dtype=float))
    return center_xy[..., None, :] + np.einsum("...ij,...kj->...ki", rot, local)


def frame_from_pose(xy: np.ndarray, pose_xy: np.ndarray, pose_heading: np.ndarray) -> np.ndarray:
    """Express global points in the frame of a pose (x forward, y left).

    Parameters
    ----------
    xy : (..., 2) global points [m]
    pose_xy : (..., 2) frame origin [m]
    pose_heading : (...) frame heading [rad]

    Returns
    -------
    (..., 2) points in the pose frame [m]
    """
    d = np.asarray(xy, dtype=float) - np.asarray(pose_xy, dtype=float)
    c, s = np.cos(pose_heading), np.sin(pose_heading)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)


def pose_to_global(xy_local: np.ndarray, pose_xy: np.ndarray, pose_heading: np.ndarray) -> np.ndarray:
    """Inverse of :func:`frame_from_pose`: local points (..., 2) to global points (..., 2) [m]."""
    xy_local = np.asarray(xy_local, dtype=float)
    c, s = np.cos(pose_heading), np.sin(pose_heading)
    x = c * xy_local[..., 0] - s * xy_local[..., 1]
    y = s * xy_local[..., 0] + c * xy_local[..., 1]
    return np.stack([x, y], -1) + np.asarray(pose_xy, dtype=float)
