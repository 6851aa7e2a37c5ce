r"""Region of interest: ``--roi auto|X,Y,W,H`` parsed and checked, and the automatic window.

A region is ``(x, y, w, h)`` in sensor pixels: columns ``x .. x+w-1``, rows ``y .. y+h-1``. It
must lie inside the sensor, and for the SNN w and h must be multiples of the Andpool block
(a 600x600 region and 10x10 blocks give the paper's 60x60 I10).

:func:`auto_roi` finds a ``size x size`` window centred on where the activity is:

1. activity map :math:`A[y, x]` = number of frames (``window_us``, default 40 ms) in which pixel
   (x, y) had at least one event, so a pixel that fires a thousand times a frame counts once per
   frame like any other (for a frame stack: the number of frames in which it is lit);
2. hot pixels removed: :math:`A' = \mathrm{median}_{3\times3}(A)`; an isolated pixel (or a pair)
   that fires all the time vanishes, an extended moving object keeps its shape;
3. background noise removed: the means :math:`S` of :math:`A' - \mathrm{median}(A')` over a
   sliding ``16 x 16`` px window (:data:`EXTENT_WINDOW`) are compared with their own robust spread
   (median :math:`m_S`, :math:`s_S = 1.4826\,\mathrm{MAD}(S)`, at least the Poisson spread
   :math:`\sqrt{\mathrm{median}(A')}/16`); pixels with :math:`S > m_S + 4 s_S` are active, with the
   excess :math:`E = \max(S - m_S - 4 s_S, 0)`. Silent parts of the sensor are not background:
   where the events cover only a rectangle of it (the 16x16 px cells with an event fill at least
   90 % of their bounding box, :func:`neuromap.frames.extent._live_box`: a readout ROI, a
   ``--sensor`` larger than the events' area) the statistics are the rectangle's and nothing
   outside it is active; if nothing stands out of the rectangle's own background, the rectangle
   is the activity (a busy square on a silent sensor). With the whole sensor's statistics a sensor
   more than half silent had m = m_S = s_S = 0, so that every noise pixel stood out: a 640x640
   window cut from a 1280x800 recording measured 862 px instead of 512 px.
   Averaging over a window averages pixel noise away (256 independent pixels: a sixteenth of the
   relative spread), so the moving robot stands out
   even where background noise lights a fifth of all pixels in every frame (5 Hz per pixel at
   40 ms frames; tested). The window is fixed in pixels, not the Andpool block: the per-pixel
   noise rates differ (the synth's log-normal spread, a real sensor's fixed pattern), so the
   background's spread grows with the recording's length while the robot adds a fixed number of
   lit frames per movement; a long, sparse recording (slow cycles, long pauses) on a small sensor
   left only the tip of one foot above the background of 8x8 or block-sized cells (issue:
   population seed 19 at cycle 2 s, pause 3 s: 3 cells, a 28.8 px extent, a 60x60 region in a
   corner);
4. the densest window: the ``size/block``-cell square window of largest total :math:`E`, summed
   per ``block x block`` cell (so scattered residual noise or weaker motion far from the robot
   cannot pull it away);
5. centred: in that window widened by half a window each side, the pixel weights
   :math:`\max(A' - \mathrm{median}(A'), 0)` of active pixels give the 2nd and 98th weighted
   percentiles along x and along y; the window of side ``size`` is centred on their midpoints
   and clamped to lie inside the sensor.

:func:`pooling_for_extent` sizes the window for sensors of every size (issue 10): the paper's
600x600 window and 10x10 Andpool are for a robot ~500 px across on a 1280x800 CeleX; on a
346x260 DAVIS they cannot exist. :func:`activity_extent` measures the robot's extent E (px) from
the same activity map (steps 2-3): E = twice the 99th percentile of the active pixels' distance
from their centroid, plus a pixel (a diameter, the same at any rotation). Every active pixel
counts the same, whatever its excess: the extent is a size, and with slow cycles the body's
vibration over the whole movement outweighs the legs' sweep, so an excess-weighted percentile
falls inside the legs. Fewer than :data:`EXTENT_MIN_AREA` active pixels: the robot cannot be
measured, a :class:`UserError` that says so and asks for ``--roi X,Y,W,H``. The Andpool block
is then :math:`b = \lceil 1.15\,E / n \rceil` (n = 60, I10's side), at most
:math:`\lfloor \min(W, H) / n \rfloor`, and the window's side is :math:`n\,b`, so I10 stays
60x60 and the SNN, every backend and the energy counters see the same 3600 inputs; what changes
is how many sensor pixels one I10 pixel pools (b x b, lit at k = ceil(and_fraction b^2) of them:
:func:`neuromap.pooling.and_threshold`) and the I_body pooling (2 x b/2 for even b, 1 x b for odd b).
Measured against the robots' true extent (:meth:`neuromap.events.synth.robot.Robot.extent_px`):
on population seeds 0-19 at their drawn timing E is 0.89-1.13 of it and gives the same block as the
8 px cells before, except seeds 5 (9 -> 10) and 8 (3 -> 4, its robot had reached 22 px outside the
region), both now the true extent's block. On seeds 0-9 x cycle {0.3, 1, 2, 4} s x pause {0, 1, 3} s
(each robot's events rendered without noise, three draws of the synth's background noise added to
its activity map: 360 maps) the 5th percentile of E / true extent went from 0.65 to 0.86 and the
robot reached more than 5 % of its extent outside the region in 9 maps instead of 38; all 9 are
seed 8, the noisiest (4.8 Hz) of the 346x260 robots, at pauses of 1-3 s, whose foot tips never
stand out of the map (block 3 instead of 4); one map (seed 8, cycle 0.3 s, pause 3 s) is refused.
``tests/test_timings.py`` keeps three slow cases of 346x260 robots.

With no active pixel after step 3 the centre of A (or of the sensor, for no events at all) is
used. A sensor smaller than ``size`` in a dimension is a :class:`UserError` by default (the
trained network's input size is fixed: silently shrinking the window would change it); with
``shrink=True`` that dimension is shrunk to the largest multiple of ``block`` that fits.
"""
from __future__ import annotations

import numpy as np

from neuromap.errors import UserError
from neuromap.frames.extent import (AUTO_BYTES_PER_PX, EXTENT_MIN_AREA, EXTENT_WINDOW, EXTENT_Z,  # noqa: F401
                                    MAP_BYTES_PER_PX, _excess, _sensor, activity_extent, auto_bytes,
                                    pooling_for_extent)

try:
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

__all__ = ["check_roi", "parse_roi", "auto_roi", "auto_roi_from_activity", "activity_map", "ActivityAccumulator",
           "auto_bytes", "activity_extent", "pooling_for_extent"]


def check_roi(roi, sensor_size, block: int | None = None, *, source: str = "region of interest") -> tuple[int, int, int, int]:
    """``(x, y, w, h)`` as ints if it is a valid region of the sensor, else :class:`UserError`.

    Valid: four integers, w, h > 0, inside ``sensor_size = (width, height)`` (not checked when
    ``sensor_size`` is None), and w, h multiples of ``block`` when given.
    """
    try:
        vals = tuple(roi)
    except TypeError:
        raise UserError(f"{source} must be X,Y,W,H, got {roi!r}") from None
    if len(vals) != 4:
        raise UserError(f"{source} must be four integers X,Y,W,H, got {len(vals)} values {list(vals)}")
    out = []
    for v in vals:
        if isinstance(v, (bool, np.bool_)):
            raise UserError(f"{source} {list(vals)} must hold integers")
        try:
            iv = int(v)
        except (TypeError, ValueError):
            raise UserError(f"{source} {list(vals)} must hold integers") from None
        if iv != v:
            raise UserError(f"{source} {list(vals)} must hold integers")
        out.append(iv)
    x, y, w, h = out
    if w <= 0 or h <= 0:
        raise UserError(f"{source} {x},{y},{w},{h}: width and height must be positive")
    if sensor_size is not None:
        W, H = _sensor(sensor_size)
        if x < 0 or y < 0 or x + w > W or y + h > H:
            raise UserError(f"{source} {x},{y},{w},{h} lies outside the {W}x{H} sensor")
    if block is not None:
        b = int(block)
        if b < 1:
            raise UserError(f"pool block size must be >= 1, got {block}")
        if w % b or h % b:
            raise UserError(f"{source} {w}x{h} is not a multiple of the {b}x{b} Andpool block")
    return x, y, w, h


def parse_roi(text, sensor_size, block: int = 10, *, flag: str = "--roi"):
    """Parse ``--roi``: ``'auto'`` (any case) returns ``'auto'``; ``'X,Y,W,H'`` returns the checked
    tuple (:func:`check_roi` with ``block``). Anything else is a :class:`UserError` naming ``flag``."""
    if not isinstance(text, str):
        if isinstance(text, (tuple, list, np.ndarray)):
            return check_roi(text, sensor_size, block, source=flag)
        raise UserError(f"{flag}: expected 'auto' or X,Y,W,H, got {text!r}")
    s = text.strip()
    if s.lower() == "auto":
        return "auto"
    parts = [p.strip() for p in s.split(",")]
    if len(parts) != 4 or not all(p.lstrip("+-").isdigit() for p in parts):
        raise UserError(f"{flag}: expected 'auto' or four integers X,Y,W,H, got {text!r}")
    return check_roi([int(p) for p in parts], sensor_size, block, source=flag)


if _nb is not None:

    @_nb.njit(cache=True, nogil=True, boundscheck=False)
    def _active_frames(ev, window, W, H, last, count):  # pragma: no cover - compiled
        """count[y*W+x] += 1 for each frame in which (x, y) has an event (last: -1 initialised)."""
        for i in range(ev.size):
            e = ev[i]
            ti = np.int64(e.t)
            x = np.int64(e.x)
            y = np.int64(e.y)
            if ti < 0 or x < 0 or y < 0 or x >= W or y >= H:
                continue
            k = ti // window
            p = y * W + x
            if last[p] != k:
                last[p] = k
                count[p] += 1


def activity_map(data, sensor_size, window_us: int = 40_000) -> np.ndarray:
    """``(H, W)`` int: in how many frames each pixel had an event (see module docstring, step 1).

    ``data`` is a structured event array (fields t, x, y) or a full-sensor frame stack
    ``(T, H, W)`` / single frame ``(H, W)`` (nonzero = lit).
    """
    W, H = _sensor(sensor_size)
    names = getattr(getattr(data, "dtype", None), "names", None)
    if names:
        if not {"t", "x", "y"} <= set(names):
            raise UserError("events must have fields t, x, y")
        if int(window_us) <= 0:
            raise UserError(f"frame window must be positive, got {window_us}")
        ev = np.ascontiguousarray(data)
        from neuromap import memory

        memory.check(MAP_BYTES_PER_PX * W * H, f"the activity map of a {W}x{H} sensor")
        if _nb is not None:
            last = np.full(W * H, -1, dtype=np.int64)
            count = np.zeros(W * H, dtype=np.int64)
            _active_frames(ev, int(window_us), W, H, last, count)
            return count.reshape(H, W)
        t = ev["t"].astype(np.int64)  # pragma: no cover - numba-less fallback
        x = ev["x"].astype(np.int64)
        y = ev["y"].astype(np.int64)
        ok = (t >= 0) & (x >= 0) & (y >= 0) & (x < W) & (y < H)
        key = np.unique((t[ok] // int(window_us)) * (W * H) + y[ok] * W + x[ok])
        return np.bincount(key % (W * H), minlength=W * H).reshape(H, W)
    a = np.asarray(data)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != (H, W):
        raise UserError(f"frames for auto ROI must be (T, {H}, {W}) for the {W}x{H} sensor, got {a.shape}")
    return np.count_nonzero(a, axis=0).astype(np.int64)


def roi_from_arg(text, block: int = 10):
    """``--roi`` text -> 'auto', an (x, y, w, h) with its syntax, block multiple and squareness
    checked (the SNN's input is one square image: :func:`neuromap.config.square_roi_problem`), or None
    when no --roi was given (use the model's). Whether it lies inside the sensor is checked when the
    recording is opened (:func:`neuromap.preprocess.preprocess_path` with ``roi_flag="--roi"``), so
    the recording is not opened just to read its sensor size."""
    from neuromap.config import square_roi_problem

    if text is None:
        return None
    roi = parse_roi(text, None, block)
    if roi != "auto" and (why := square_roi_problem(roi[2], roi[3])) is not None:
        raise UserError(f"--roi {','.join(map(str, roi))}: {why}")
    return roi


class ActivityAccumulator:
    """:func:`activity_map` built chunk by chunk (time-sorted chunks of one stream), so the auto
    ROI of a recording larger than memory costs one pass and an (H, W) counter."""

    def __init__(self, sensor_size, window_us: int = 40_000):
        self.W, self.H = _sensor(sensor_size)
        self.window_us = int(window_us)
        from neuromap import memory

        # the two counters, and the analysis of the map (activity_extent, auto_roi_from_activity)
        memory.check(auto_bytes((self.W, self.H)), f"the activity map of a {self.W}x{self.H} sensor")
        self._last = np.full(self.W * self.H, -1, dtype=np.int64)
        self._count = np.zeros(self.W * self.H, dtype=np.int64)

    def add(self, events: np.ndarray) -> None:
        ev = np.ascontiguousarray(events)
        if not ev.size:
            return
        if _nb is not None:
            _active_frames(ev, self.window_us, self.W, self.H, self._last, self._count)
            return
        k = ev["t"].astype(np.int64) // self.window_us  # pragma: no cover - numba-less fallback
        p = ev["y"].astype(np.int64) * self.W + ev["x"].astype(np.int64)
        key = np.unique(k * (self.W * self.H) + p)
        kk, pp = key // (self.W * self.H), key % (self.W * self.H)
        new = self._last[pp] != kk
        np.add.at(self._count, pp[new], 1)
        np.maximum.at(self._last, pp, kk)

    @property
    def map(self) -> np.ndarray:
        return self._count.reshape(self.H, self.W)


def _wpercentile(weights: np.ndarray, q: float) -> float:
    c = np.cumsum(weights, dtype=np.float64)
    return float(np.searchsorted(c, q * c[-1]))


def _centre(weights2d: np.ndarray) -> tuple[float, float] | None:
    """Midpoint of the 2nd..98th weighted percentiles along x and y, or None if no weight."""
    if not weights2d.any():
        return None
    wx = weights2d.sum(axis=0)
    wy = weights2d.sum(axis=1)
    cx = 0.5 * (_wpercentile(wx, 0.02) + _wpercentile(wx, 0.98)) + 0.5
    cy = 0.5 * (_wpercentile(wy, 0.02) + _wpercentile(wy, 0.98)) + 0.5
    return cx, cy


def auto_roi(data, sensor_size, size: int = 600, block: int = 10, *, window_us: int = 40_000,
             shrink: bool = False) -> tuple[int, int, int, int]:
    """A ``size x size`` region ``(x, y, w, h)`` centred on the activity of ``data`` (events or a
    full-sensor frame stack), robust to background noise and hot pixels; see the module docstring
    for the method. ``size`` must be a multiple of ``block``."""
    return auto_roi_from_activity(activity_map(data, sensor_size, window_us), sensor_size, size, block,
                                  shrink=shrink)


def auto_roi_from_activity(activity: np.ndarray, sensor_size, size: int = 600, block: int = 10, *,
                           shrink: bool = False) -> tuple[int, int, int, int]:
    """:func:`auto_roi` from a precomputed (H, W) activity map (steps 2-5 of the module docstring)."""
    W, H = _sensor(sensor_size)
    size, block = int(size), int(block)
    if block < 1 or size < block or size % block:
        raise UserError(f"auto ROI size {size} must be a positive multiple of the {block}x{block} Andpool block")
    w = h = size
    if W < size or H < size:
        if not shrink:
            raise UserError(f"the {W}x{H} sensor is smaller than the {size}x{size} auto region of interest; "
                            f"give --roi X,Y,W,H inside the sensor or a smaller roi_size")
        w = min(size, W // block * block)
        h = min(size, H // block * block)
        if w == 0 or h == 0:
            raise UserError(f"the {W}x{H} sensor is smaller than one {block}x{block} Andpool block")
    a = np.asarray(activity)
    if a.shape != (H, W):
        raise UserError(f"activity map must be ({H}, {W}) for the {W}x{H} sensor, got {a.shape}")
    # 2. hot pixels; 3. the windows that stand out of the background, summed per block x block cell
    af, m, ex = _excess(a)
    gh, gw = -(-H // block), -(-W // block)
    pad = np.zeros((gh * block, gw * block))
    pad[:H, :W] = ex
    eg = pad.reshape(gh, block, gw, block).sum(axis=(1, 3))
    del pad
    centre = None
    if eg.any():
        # 4. densest window of above-background activity
        sh, sw = h // block, w // block
        c = np.zeros((gh + 1, gw + 1))
        c[1:, 1:] = eg.cumsum(0).cumsum(1)
        win = c[sh:, sw:] - c[:-sh, sw:] - c[sh:, :-sw] + c[:-sh, :-sw]
        i, j = np.unravel_index(int(np.argmax(win)), win.shape)
        # 5. centre of the above-background activity of active pixels in and around that window
        ya, yb = max(i * block - h // 2, 0), min(i * block + h + h // 2, H)
        xa, xb = max(j * block - w // 2, 0), min(j * block + w + w // 2, W)
        e = np.subtract(af[ya:yb, xa:xb], np.float32(m), dtype=np.float32)
        np.maximum(e, 0.0, out=e)
        e[ex[ya:yb, xa:xb] <= 0] = 0.0
        cc = _centre(e)
        if cc is not None:
            centre = (xa + cc[0], ya + cc[1])
    del af, ex
    if centre is None:
        cc = _centre(a.astype(np.float32))
        centre = cc if cc is not None else (W / 2.0, H / 2.0)
    x0 = int(np.clip(int(round(centre[0] - w / 2.0)), 0, W - w))
    y0 = int(np.clip(int(round(centre[1] - h / 2.0)), 0, H - h))
    return x0, y0, w, h
