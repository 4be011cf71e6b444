"""WaleNet (PyPI ``wale-net`` 3.0.3) as a riskplan predictor: a thin adapter, computed once per scenario.

WaleNet predicts each vehicle's future centre as a Gaussian (mean and 2x2 covariance per 0.1 s
step, 4 s) from a 3 s position history, the histories of its neighbours on a 13 x 3 grid and a
256 x 256 image of the lane boundaries around it. This module uses WaleNet's own network, weights
and coordinate transforms (``prediction.utils``); it does not call ``WaleNet.step``, because that
reads the scenario's recorded trajectories directly: its "current" state is the trajectory's
``state_list[k - initial_time_step]``, i.e. the state one step *after* k (CommonRoad trajectories
start at ``initial_time_step + 1``), and its neighbour test indexes ``state_list[k]`` without the
initial-time offset (a future state for obstacles that appear later). Here every input is built
from :func:`observed`, a copy of the obstacle arrays truncated after the current step, so no
recorded future can reach the network (checked by tests/test_wale_net.py).

What differs from ``WaleNet.step`` besides that:

* the scene image is rendered by :func:`render_scene`, a vectorised form of WaleNet's
  ``generate_self_rendered_sc_img`` (the same image, pixel for pixel, checked by a test) that skips
  the lane boundaries with no vertex inside the window;
* all (obstacle, step) pairs of a scenario go through the network in batches;
* the ego vehicle is not one of the neighbours (replayed obstacles do not react to it, so the
  predictions are the same for every planner and are cached per scenario);
* covariances are symmetrised with eigenvalues floored at ``min_variance``.

Fallback (the calibrated constant-velocity model of :mod:`riskplan.scenario.prediction`) for:
static obstacles, obstacles that are not vehicles (pedestrians, bicycles, ...), obstacles observed
for fewer than ``min_history`` steps (too short a history, or just appeared mid-scenario), and
scenarios whose step is not WaleNet's 0.1 s.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from riskplan.scenario.model import ObstacleSet
from riskplan.types import Predictions

VEHICLE_KINDS = ("car", "truck", "bus", "motorcycle", "priorityVehicle", "taxi", "unknown")
"""CommonRoad obstacle types WaleNet predicts (it was trained on road vehicles); others fall back."""

WALE_DT = 0.1
"""WaleNet's step [s]."""


class PredictionError(RuntimeError):
    """A predictor produced an unusable prediction (non-finite numbers)."""


def default_cache_dir() -> str:
    """``$RISKPLAN_PREDICTION_CACHE`` or ``~/.cache/riskplan/predictions``."""
    return os.environ.get("RISKPLAN_PREDICTION_CACHE") or str(Path.home() / ".cache" / "riskplan" / "predictions")


@dataclass(frozen=True)
class WaleNetConfig:
    """Settings of the WaleNet predictor.

    Attributes
    ----------
    min_history : observed steps (current included) an obstacle needs before WaleNet predicts it
        (10 = 1 s); below it the fallback model is used. WaleNet's own ``min_obs_length`` is 0 (it
        pads a missing history with zeros); 1 s keeps the zero padding to at most 2 s of its 3 s.
    min_variance : floor of the covariance eigenvalues [m^2]
    batch_size : (obstacle, step) pairs per network call
    torch_threads : intra-op threads of torch (1: bench workers are processes, one per core)
    cache : keep each scenario's predictions in ``cache_dir`` (npz keyed by file hash and settings)
    cache_dir : folder of the cache (None: :func:`default_cache_dir`)
    lock_wait_s : a process finding another one computing the same scenario waits this long for
        its file before computing it too [s] (bench workers run the planners of one scenario together)
    """

    min_history: int = 10
    min_variance: float = 1e-4
    batch_size: int = 16
    torch_threads: int = 1
    cache: bool = True
    cache_dir: str | None = None
    lock_wait_s: float = 900.0

    def __post_init__(self) -> None:
        if self.min_history < 1 or self.batch_size < 1 or self.torch_threads < 1:
            raise ValueError("WaleNetConfig.min_history, batch_size and torch_threads must be >= 1")
        if not self.min_variance > 0:
            raise ValueError("WaleNetConfig.min_variance must be positive")


def observed(obstacles: ObstacleSet, time_step: int) -> ObstacleSet:
    """Copy of ``obstacles`` with only steps ``0 .. time_step`` (what has been observed at ``time_step``)."""
    k = max(0, min(time_step, obstacles.n_steps - 1)) + 1
    if time_step >= obstacles.n_steps:
        k = obstacles.n_steps
    return ObstacleSet(obstacles.ids.copy(), obstacles.size.copy(), obstacles.xy[:, :k].copy(),
                       obstacles.heading[:, :k].copy(), obstacles.velocity[:, :k].copy(),
                       obstacles.valid[:, :k].copy(), obstacles.static.copy(), obstacles.kinds)


def history_length(valid: np.ndarray) -> np.ndarray:
    """Steps each obstacle has been observed without a gap up to the last column: (M, K) bool -> (M,) int."""
    rev = valid[:, ::-1]
    gap = ~rev
    first_gap = np.where(gap.any(axis=1), gap.argmax(axis=1), valid.shape[1])
    return first_gap.astype(int)


# ---------------------------------------------------------------------------------------------
# scene image


@dataclass(frozen=True)
class LaneBoundaries:
    """The map's lane boundaries as WaleNet draws them (road boundary 255, lane marking 127).

    Attributes
    ----------
    points : (P, 2) all boundary vertices [m], polylines one after another
    start : (L + 1,) index of each polyline's first vertex in ``points`` (and the end)
    value : (L,) pixel value of each polyline
    """

    points: np.ndarray
    start: np.ndarray
    value: np.ndarray

    @staticmethod
    def from_lanelet_network(lanelet_network) -> LaneBoundaries:
        """Left then right boundary of each lanelet in the network's order (as WaleNet)."""
        lines, values = [], []
        for lanelet in lanelet_network.lanelets:
            lines.append(np.asarray(lanelet.left_vertices, float))
            values.append(255 if lanelet.adj_left is None else 127)
            lines.append(np.asarray(lanelet.right_vertices, float))
            values.append(255 if lanelet.adj_right is None else 127)
        start = np.concatenate([[0], np.cumsum([len(v) for v in lines])]).astype(int)
        pts = np.concatenate(lines) if lines else np.zeros((0, 2))
        return LaneBoundaries(pts, start, np.asarray(values, float))


def render_scene(bounds: LaneBoundaries, position: np.ndarray, orientation: float, watch_radius: float = 64.0,
                 res: int = 256) -> np.ndarray:
    """WaleNet's self-rendered scene image around a pose.

    Parameters
    ----------
    bounds : the map's lane boundaries
    position : (2,) centre of the image [m]
    orientation : WaleNet's rotation [rad] (the obstacle's heading minus pi/2: heading points up)
    watch_radius : half the side of the square window [m]
    res : pixels per side

    Returns
    -------
    (res, res) float image: 0 background, 127 lane markings, 255 road boundaries
    """
    c, s = math.cos(orientation), math.sin(orientation)
    d = bounds.points - np.asarray(position, float)
    rel = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], -1)
    inside = np.max(np.abs(rel), axis=1) <= watch_radius
    pixel = 2 * watch_radius / res
    step = pixel * 0.8
    img = np.zeros((res, res))
    n_lines = len(bounds.value)
    if n_lines == 0:
        return img
    any_in = np.add.reduceat(inside.astype(int), bounds.start[:-1]) > 0
    cols, rows, vals = [], [], []
    for j in np.flatnonzero(any_in):
        a, b = bounds.start[j], bounds.start[j + 1]
        if b <= a:
            continue
        ins = inside[a:b]
        keep = ins.copy()
        keep[1:] |= ins[:-1]  # a point just after the window (continues the line to the border)
        keep[:-1] |= ins[1:]  # a point just before it
        line = rel[a:b][keep]
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        ev = np.arange(0, arc[-1], step)
        if ev.size == 0:
            continue
        x = np.interp(ev, arc, line[:, 0])
        y = np.interp(ev, arc, line[:, 1])
        cols.append(x // pixel + res / 2)
        rows.append(y // pixel + res / 2)
        vals.append(np.full(ev.size, bounds.value[j]))
    if not cols:
        return img
    px, py, pv = np.concatenate(cols), np.concatenate(rows), np.concatenate(vals)
    ok = ~((np.maximum(px, py) > res - 1) | (np.minimum(px, py) < 0))
    img[py[ok].astype(int), px[ok].astype(int)] = pv[ok]
    return img


# ---------------------------------------------------------------------------------------------
# network


_NET = None


def _load_network(threads: int):
    """WaleNet's prediction network with its shipped weights (CPU), loaded once per process."""
    global _NET
    import torch

    torch.set_num_threads(threads)
    if _NET is None:
        import prediction
        from prediction.utils.model import predictionNet

        root = Path(prediction.__file__).resolve().parent
        with open(root / "configs" / "best_config.json") as fh:
            args = json.load(fh)
        with open(root / "configs" / "online" / "default.json") as fh:
            online = json.load(fh)
        args["online_layer"] = online["online_layer"]
        args["on_pred_learn_method"] = online["on_pred_learn_method"]
        args["use_cuda"] = False
        net = predictionNet(args)
        state = torch.load(root / "trained_models" / "best_model.tar", map_location="cpu", weights_only=False)
        net.load_state_dict(state)
        net.eval()
        for name in ("sc_conv2", "sc_conv3", "sc_conv4", "sc_conv5", "sc_conv6", "sc_conv7", "sc_conv8"):
            getattr(net, name).to(memory_format=torch.channels_last)  # scene convolutions: faster channels-last
        _NET = (net, args)
    return _NET


def first_scene_layer(conv, img):
    """``maxpool2x2(conv(img))`` for WaleNet's first scene layer (3 x 3, 1 -> C channels, padding 1), sparse.

    The scene images are ~1 % non-zero: a pooled cell whose 4 x 4 input patch is all zero is the
    bias; only the other cells are computed (same result up to float rounding, checked by a test).

    Parameters
    ----------
    conv : torch Conv2d(1, C, 3, padding=1); img : (B, 1, H, W) tensor, H and W even

    Returns
    -------
    xpad : (B, H / 2 + 2, W / 2 + 2, C) tensor: the output, channels last, zero-padded by one cell
        (the input of :func:`sparse_layer`)
    active : (B, H / 2, W / 2) bool tensor: the cells that differ from the bias
    """
    import torch
    import torch.nn.functional as F

    b, _, h, w = img.shape
    weight = conv.weight[:, 0]  # (C, 3, 3)
    ch = weight.shape[0]
    eff = torch.zeros(4, 4, 4, ch, dtype=weight.dtype)  # patch row, patch col, pooled position, channel
    for pos, (di, dj) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        eff[di:di + 3, dj:dj + 3, pos] = weight.permute(1, 2, 0)
    eff = eff.reshape(16, 4 * ch)
    xp = F.pad(img[:, 0], (1, 1, 1, 1))
    win = xp.unfold(1, 4, 2).unfold(2, 4, 2)  # (B, H/2, W/2, 4, 4) view: the input patch of each pooled cell
    active = F.max_pool2d((xp != 0).to(img.dtype)[:, None], 4, 2)[:, 0] > 0
    bi, ii, jj = torch.nonzero(active, as_tuple=True)
    out = _padded(b, h // 2, w // 2, ch, conv.bias)
    if bi.numel():
        out[bi, ii + 1, jj + 1] = (win[bi, ii, jj].reshape(-1, 16) @ eff).reshape(-1, 4, ch).amax(1) + conv.bias
    return out, active


def _padded(b: int, h: int, w: int, c: int, fill):
    """(b, h + 2, w + 2, c) tensor: ``fill`` (broadcast) inside, a zero border one cell wide."""
    import torch

    out = torch.empty(b, h + 2, w + 2, c, dtype=fill.dtype)
    out[:, 1:-1, 1:-1] = fill
    out[:, 0], out[:, -1], out[:, :, 0], out[:, :, -1] = 0.0, 0.0, 0.0, 0.0
    return out


def sparse_conv_pool(conv, img):
    """:func:`first_scene_layer` as a (B, C, H / 2, W / 2) tensor (NCHW shape, channels-last memory)."""
    return first_scene_layer(conv, img)[0][:, 1:-1, 1:-1].permute(0, 3, 1, 2)


SPARSE_LAYERS = 3
"""Scene layers after the first computed sparsely (sc_conv2..4, at 128, 64 and 32 pixels); from the
fifth on more than a quarter of the cells differ from the background and the dense convolution is cheaper."""

_BACKGROUND: dict[int, list] = {}


def scene_background(net) -> list:
    """Each scene layer's output (after its max-pool) for an all-zero image: list of (C, H, W) tensors.

    The scene CNN has no activation between its layers (convolution, then max-pool), so a cell of a
    layer's output differs from this background only where its receptive field touches a non-zero
    input pixel; everywhere else it *is* the background (zero padding at the border included).
    """
    import torch
    import torch.nn.functional as F

    key = id(net)
    if key not in _BACKGROUND:
        out, x = [], torch.zeros(1, 1, 256, 256)
        with torch.inference_mode():
            for i in range(1, 9):
                x = F.max_pool2d(getattr(net, f"sc_conv{i}")(x), 2)
                out.append(x[0].clone())
        _BACKGROUND[key] = out
    return _BACKGROUND[key]


def sparse_layer(conv, xpad, active, background):
    """``maxpool2x2(conv(x))`` of one 3 x 3, padding-1 scene layer, computed only where it can differ
    from the background.

    Parameters
    ----------
    conv : torch Conv2d(C, O, 3, padding=1)
    xpad : (B, H + 2, W + 2, C) tensor: the layer's input, channels last, zero-padded by one cell;
        equal to the previous layer's background outside ``active``
    active : (B, H, W) bool tensor: input cells that may differ from the background
    background : (O, H / 2, W / 2) tensor: this layer's output for an all-zero image

    Returns
    -------
    (B, H / 2 + 2, W / 2 + 2, O) padded output (channels last) and its (B, H / 2, W / 2) active cells.
    A pooled cell's 4 x 4 input patch is gathered once and its four convolutions are one product
    with a (16 C, 4 O) weight; the result equals the dense layer up to float rounding (tested).
    """
    import torch
    import torch.nn.functional as F

    b, hp, wp, c = xpad.shape
    o = conv.out_channels
    # a pooled cell (i, j) pools conv outputs 2i..2i+1, which read inputs 2i-1..2i+2: a 4-wide window
    pooled = F.max_pool2d(active[:, None].to(xpad.dtype), 4, 2, padding=1)[:, 0] > 0
    bi, ii, jj = torch.nonzero(pooled, as_tuple=True)
    out = _padded(b, (hp - 2) // 2, (wp - 2) // 2, o, background.permute(1, 2, 0))
    if bi.numel():
        w = conv.weight.permute(2, 3, 1, 0)  # (3, 3, C, O)
        eff = torch.zeros(4, 4, c, 4, o, dtype=w.dtype)
        for pos, (di, dj) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            eff[di:di + 3, dj:dj + 3, :, pos] = w
        eff = eff.reshape(16 * c, 4 * o)
        base = (bi * hp + 2 * ii) * wp + 2 * jj
        offs = torch.tensor([r * wp + q for r in range(4) for q in range(4)])
        patches = xpad.reshape(-1, c)[(base[:, None] + offs).reshape(-1)].reshape(-1, 16 * c)
        out[bi, ii + 1, jj + 1] = (patches @ eff).reshape(-1, 4, o).amax(1) + conv.bias
    return out, pooled


def fast_forward(net, hist, nbrs, img):
    """WaleNet's ``predictionNet.forward`` (its default decoder) with the first scene layers sparse.

    The same layers in the same order as the network's forward pass (checked against it by a test);
    ``maxpool(sc_conv1(img))`` is computed by :func:`first_scene_layer` and the next
    :data:`SPARSE_LAYERS` by :func:`sparse_layer` (only the cells that differ from the background).

    Parameters
    ----------
    hist : (30, B, 2), nbrs : (30, 39 B, 2), img : (B, 1, 256, 256) tensors

    Returns
    -------
    (40, B, 5) tensor: mean x, y, inverse sigmas, correlation (WaleNet's output activation)
    """
    act = net.leaky_relu
    _, h_hist = net.enc_lstm(act(net.ip_emb(hist)))
    hist_enc = act(net.dyn_emb(h_hist.view(h_hist.shape[1], h_hist.shape[2])))
    _, h_nbrs = net.enc_lstm(act(net.ip_emb(nbrs)))
    nbrs_enc = h_nbrs.view(h_nbrs.shape[1], h_nbrs.shape[2])
    xpad, active = first_scene_layer(net.sc_conv1, img)
    background = scene_background(net)
    for i in range(2, 2 + SPARSE_LAYERS):
        xpad, active = sparse_layer(getattr(net, f"sc_conv{i}"), xpad, active, background[i - 1])
    x = xpad[:, 1:-1, 1:-1].permute(0, 3, 1, 2)
    for i in range(2 + SPARSE_LAYERS, 9):
        x = net.sc_maxpool(getattr(net, f"sc_conv{i}")(x))
    scene = x.squeeze(2).squeeze(2)
    soc = nbrs_enc.reshape(hist.shape[1], net.grid_size[1], net.grid_size[0], net.encoder_size).permute(0, 3, 2, 1)
    soc = net.soc_maxpool(act(net.conv_3x1(act(net.soc_conv(soc))))).view(-1, net.soc_embedding_size)
    return net.decode(torch_cat((soc, hist_enc, scene)), None)


def torch_cat(parts):
    import torch

    return torch.cat(parts, 1)


def _model_digest() -> str:
    import prediction

    path = Path(prediction.__file__).resolve().parent / "trained_models" / "best_model.tar"
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        h.update(fh.read())
    return h.hexdigest()[:12]


def network_inputs(past: ObstacleSet, index: int, bounds: LaneBoundaries, in_length: int, watch_radius: float):
    """WaleNet's inputs for obstacle ``index`` of an observed history (its last column is now).

    Returns
    -------
    hist : (in_length, 2), nbrs : (in_length, 39, 2) (NaN as 0, WaleNet's grid order),
    img : (256, 256), translation (2,), rotation [rad]
    """
    from prediction.utils.geometry import transform_trajectories
    from prediction.utils.preprocessing import generate_nbr_array

    k = past.n_steps - 1
    xy = np.where(past.valid[..., None], past.xy, np.nan)
    translation = past.xy[index, k].copy()
    rotation = float(past.heading[index, k]) - math.pi / 2
    idx = np.arange(k - in_length + 1, k + 1)
    hist = np.where((idx >= 0)[:, None], xy[index, np.clip(idx, 0, None)], np.nan)
    hist = transform_trajectories([hist], translation, rotation)[0]
    dyn = np.flatnonzero(~past.static)
    trans = transform_trajectories([xy[j] for j in dyn], translation, rotation)
    nbrs, _, _, _ = generate_nbr_array(trans, k, pp=in_length, initial_time_step_list=[0] * len(trans))
    nbrs = np.swapaxes(nbrs.reshape(nbrs.shape[0] * nbrs.shape[1], nbrs.shape[2], nbrs.shape[3]), 0, 1)
    img = render_scene(bounds, translation, rotation, watch_radius)
    return np.nan_to_num(hist), np.nan_to_num(nbrs), img, translation, rotation


def _spd(cov: np.ndarray, floor: float) -> np.ndarray:
    sym = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    w, v = np.linalg.eigh(sym)
    w = np.maximum(w, floor)
    out = (v * w[..., None, :]) @ np.swapaxes(v, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


@dataclass
class ScenarioTable:
    """WaleNet predictions of one scenario: one row per predicted (obstacle, step) pair.

    Attributes
    ----------
    obstacle : (P,) obstacle index into the ObstacleSet; step : (P,) time step
    xy : (P, 40, 2) means [m] at 0.1 .. 4 s; cov : (P, 40, 2, 2) [m^2]
    compute_s : seconds spent computing (0 when loaded from the cache); steps : steps covered
    """

    obstacle: np.ndarray
    step: np.ndarray
    xy: np.ndarray
    cov: np.ndarray
    compute_s: float = 0.0
    steps: int = 0
    from_cache: bool = False


class WaleNetPredictor:
    """WaleNet for dynamic vehicles with enough history, the fallback predictor for everything else.

    :meth:`prepare` (called by the simulator before a run) computes, or loads from the cache, the
    predictions of every step of the scenario; :meth:`predict` then reads them.
    """

    def __init__(self, config: WaleNetConfig = WaleNetConfig(), fallback=None) -> None:
        from riskplan.scenario.prediction import calibrated_constant_velocity

        self.config = config
        self.fallback = fallback or calibrated_constant_velocity()
        self._table: ScenarioTable | None = None
        self._obstacles: ObstacleSet | None = None
        self._lookup: dict[tuple[int, int], int] = {}
        self.last_prepare_s = 0.0

    @property
    def name(self) -> str:
        return "wale-net"

    def cache_key(self, scenario_path: str, n_steps: int) -> str:
        """File hash of the scenario + settings that change the predictions."""
        h = hashlib.sha256(Path(scenario_path).read_bytes())
        h.update(json.dumps({"min_history": self.config.min_history, "min_variance": self.config.min_variance,
                             "n_steps": n_steps, "model": _model_digest(), "adapter": 1}, sort_keys=True).encode())
        return h.hexdigest()[:20]

    def prepare(self, scenario) -> ScenarioTable:
        """Predictions of every step 0 .. n_steps - 1 of ``scenario`` (cached on disk)."""
        t0 = time.perf_counter()
        obstacles = scenario.obstacles
        path = None
        if self.config.cache and scenario.path and Path(scenario.path).is_file():
            folder = Path(self.config.cache_dir or default_cache_dir())
            path = folder / f"{Path(scenario.path).stem}-{self.cache_key(scenario.path, obstacles.n_steps)}.npz"
            if path.is_file():
                try:
                    with np.load(path) as z:
                        table = ScenarioTable(z["obstacle"], z["step"], z["xy"], z["cov"], float(z["compute_s"]),
                                              int(z["steps"]), True)
                    return self._use(obstacles, table, t0)
                except (OSError, KeyError, ValueError):
                    pass  # a damaged file is recomputed
        lock = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            lock = _acquire(path, self.config.lock_wait_s)
            if lock is None and path.is_file():  # another process computed it meanwhile
                return self.prepare(scenario)
        try:
            table = self.compute(obstacles, load_lane_boundaries(scenario.path), scenario.dt)
            if path is not None:
                tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez_compressed(tmp, obstacle=table.obstacle, step=table.step, xy=table.xy, cov=table.cov,
                                    compute_s=table.compute_s, steps=table.steps)
                os.replace(tmp, path)
        finally:
            if lock is not None:
                lock.unlink(missing_ok=True)
        return self._use(obstacles, table, t0)

    def prepare_steps(self, scenario, steps) -> ScenarioTable:
        """Predictions of the given steps only (not cached; for calibration samples)."""
        t0 = time.perf_counter()
        table = self.compute(scenario.obstacles, load_lane_boundaries(scenario.path), scenario.dt, steps=list(steps))
        return self._use(scenario.obstacles, table, t0)

    def _use(self, obstacles: ObstacleSet, table: ScenarioTable, t0: float) -> ScenarioTable:
        self._obstacles, self._table = obstacles, table
        self._lookup = {(int(i), int(k)): r for r, (i, k) in enumerate(zip(table.obstacle, table.step, strict=True))}
        self.last_prepare_s = time.perf_counter() - t0
        return table

    def eligible(self, past: ObstacleSet, dt: float) -> np.ndarray:
        """(M,) bool: obstacles WaleNet predicts at the last observed step (the others fall back)."""
        k = past.n_steps - 1
        ok = past.valid[:, k] & ~past.static & (history_length(past.valid) >= self.config.min_history)
        if past.kinds is not None:
            ok &= np.array([kind in VEHICLE_KINDS for kind in past.kinds], bool)
        if abs(dt - WALE_DT) > 1e-9:
            ok[:] = False
        return ok

    def compute(self, obstacles: ObstacleSet, bounds: LaneBoundaries, dt: float, steps=None) -> ScenarioTable:
        """Network predictions for every eligible (obstacle, step), each step from its observed past only."""
        import torch
        from prediction.utils.geometry import transform_back

        t0 = time.perf_counter()
        net, args = _load_network(self.config.torch_threads)
        steps = range(obstacles.n_steps) if steps is None else steps
        pairs, inputs = [], []
        for k in steps:
            past = observed(obstacles, k)
            for i in np.flatnonzero(self.eligible(past, dt)):
                pairs.append((int(i), int(k)))
                inputs.append(network_inputs(past, int(i), bounds, args["in_length"], args["watch_radius"]))
        n = len(pairs)
        out_len = args["out_length"]
        xy = np.zeros((n, out_len, 2))
        cov = np.zeros((n, out_len, 2, 2))
        bs = self.config.batch_size
        with torch.inference_mode():
            for a in range(0, n, bs):
                chunk = inputs[a:a + bs]
                hist = torch.from_numpy(np.stack([c[0] for c in chunk], 1)).float()
                nbrs = torch.from_numpy(np.concatenate([c[1] for c in chunk], 1)).float()
                img = torch.from_numpy(np.stack([c[2] for c in chunk])[:, None]).float()
                fut = fast_forward(net, hist, nbrs, img).numpy().astype(float)  # (40, B, 5)
                for b, c in enumerate(chunk):
                    pos, sig = transform_back(fut[:, b].copy(), c[3], c[4])
                    xy[a + b], cov[a + b] = pos, sig
        finite = np.isfinite(cov).all(axis=(1, 2, 3))
        cov[finite] = _spd(cov[finite], self.config.min_variance)
        pairs_arr = np.asarray(pairs, int).reshape(-1, 2)
        return ScenarioTable(pairs_arr[:, 0], pairs_arr[:, 1], xy, cov, time.perf_counter() - t0, len(steps))

    def predict(self, obstacles: ObstacleSet, time_step: int, n_steps: int, dt: float) -> Predictions:
        """Predictions for steps ``time_step .. time_step + n_steps`` (WaleNet rows where it predicts).

        Raises
        ------
        PredictionError when a prediction is not finite; ValueError for more than 40 steps.
        """
        out_len = 40
        if n_steps > out_len:
            raise ValueError(f"wale-net predicts {out_len} steps (4 s), {n_steps} asked")
        if self._obstacles is not obstacles:
            # not prepared for this scenario: compute this step alone, without a map (no lane image)
            raise RuntimeError("WaleNetPredictor.predict needs prepare(scenario) first")
        base = self.fallback.predict(obstacles, time_step, n_steps, dt)
        index = {int(v): j for j, v in enumerate(obstacles.ids)}
        xy, heading, cov = base.xy.copy(), base.heading.copy(), base.cov.copy()
        for row, oid in enumerate(base.ids):
            r = self._lookup.get((index[int(oid)], int(time_step)))
            if r is None:
                continue
            mean = np.vstack([xy[row, :1], self._table.xy[r, :n_steps]])
            c = self._table.cov[r, :n_steps]
            if not (np.isfinite(mean).all() and np.isfinite(c).all()):
                raise PredictionError(f"wale-net prediction of obstacle {int(oid)} at step {time_step} is not finite")
            xy[row] = mean
            cov[row, 1:] = c
            cov[row, 0] = c[0]
            d = np.diff(mean, axis=0)
            moving = np.linalg.norm(d, axis=1) > 0.05
            hd = heading[row].copy()
            for q in range(1, n_steps + 1):
                hd[q] = math.atan2(d[q - 1, 1], d[q - 1, 0]) if moving[q - 1] else hd[q - 1]
            heading[row] = hd
        return Predictions(base.ids, xy, heading, cov, base.size, base.valid, self.name)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _acquire(path: Path, wait_s: float) -> Path | None:
    """Lock ``path`` for computing (``path.lock`` holding the pid); None once another process has made
    ``path`` (also when it appears just as its lock is released: a waiter never computes a finished
    file again) or after ``wait_s`` (then this process computes too, without the lock)."""
    lock = path.with_suffix(".lock")
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            if path.is_file():  # the holder we waited for finished between our check and this lock
                lock.unlink(missing_ok=True)
                return None
            return lock
        except FileExistsError:
            pass
        if path.is_file():
            return None
        try:
            holder = int(lock.read_text() or "0")
        except (OSError, ValueError):
            holder = 0
        if holder and not _alive(holder):  # a killed process left it
            lock.unlink(missing_ok=True)
            continue
        if time.monotonic() > deadline:
            return None
        time.sleep(0.5)


def load_lane_boundaries(scenario_path: str) -> LaneBoundaries:
    """The lane boundaries of a CommonRoad file (the static map only)."""
    from commonroad.common.file_reader import CommonRoadFileReader

    sc, _ = CommonRoadFileReader(scenario_path).open(lanelet_assignment=False)
    return LaneBoundaries.from_lanelet_network(sc.lanelet_network)


def config_dict(config: WaleNetConfig) -> dict:
    return asdict(config)
