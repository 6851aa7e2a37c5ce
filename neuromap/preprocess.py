"""From a recording to what the SNN sees: ROI, 40 ms frames, Andpool, leg-estimator images.

:func:`preprocess_path` streams a file chunk by chunk and :func:`preprocess` an in-memory
recording, both through :func:`preprocess_chunks`, which frames blocks of 32 frames at a time (a
600x600 frame stack is never held whole) and returns the flattened I10 input frames together with the per-frame activity the
energy accounting needs and the I_body images the leg estimator needs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuromap.config import ModelConfig
from neuromap.errors import UserError
from neuromap.events import Recording
from neuromap.frames.binning import n_frames
from neuromap.pooling import andpool, orpool

BLOCK_FRAMES = 32  # frames framed at once: 32 x 600 x 600 bool = 11.5 MB


@dataclass
class Preprocessed:
    """Per-frame products of one recording (T frames)."""

    i10: np.ndarray               # (T, H10, W10) bool, the SNN input
    body: np.ndarray              # (T, H10, W10) bool, Orpool(Andpool_2(I0)) for the leg estimator
    events_per_frame: np.ndarray  # (T,) int, events inside the ROI
    i0_lit_per_frame: np.ndarray  # (T,) int, lit pixels of the cropped binary frame I0
    roi: tuple[int, int, int, int]
    dt: float
    n_events: int                 # all events of the recording (whole sensor)
    meta: dict = field(default_factory=dict)
    #: (T, H/p, ceil(W/p/8)) uint8: I0 OR-pooled by p = :func:`preview_pool` and bit-packed along
    #: x, for display only (``roi_frames.npz`` of a run directory, ``neuromap animate``)
    preview: np.ndarray | None = None
    pooling: dict = field(default_factory=dict)   # auto ROI with auto_pool: the and_block etc. used (cfg keys)

    @property
    def n_frames(self) -> int:
        return len(self.i10)

    def config(self, cfg: ModelConfig) -> ModelConfig:
        """``cfg`` as these frames were made with it: this ROI, and the Andpool block (and the ROI
        side, the I_body pooling) an auto ROI chose, which every output of the run must record
        (the summary, ``roi_frames.npz``, the energy counts read them)."""
        return cfg.replace(roi=tuple(int(v) for v in self.roi), **self.pooling)

    @property
    def flat(self) -> np.ndarray:
        """I10 frames as (T, N) bool, the SNN's input spikes."""
        return self.i10.reshape(len(self.i10), -1)

    @property
    def i10_lit_per_frame(self) -> np.ndarray:
        return self.flat.sum(axis=1)


def _check_roi(roi, sensor_size, cfg: ModelConfig) -> tuple[int, int, int, int]:
    x, y, w, h = (int(v) for v in roi)
    W, H = sensor_size
    if x < 0 or y < 0 or x + w > W or y + h > H:
        raise UserError(f"region of interest {x},{y},{w},{h} lies outside the {W}x{H} sensor")
    if w % cfg.and_block or h % cfg.and_block:
        raise UserError(f"region of interest {w}x{h} is not a multiple of the {cfg.and_block}x{cfg.and_block} Andpool")
    return (x, y, w, h)


def preview_pool(and_block: int) -> int:
    """OR-pool block of the display copy of I0: half the Andpool block when that is even (600x600
    -> 120x120 for the 10x10 Andpool), else the Andpool block; it always divides the ROI."""
    return and_block // 2 if and_block % 2 == 0 else and_block


def frame_bytes(cfg: ModelConfig) -> int:
    """Memory one frame of a recording costs from preprocessing to the SNN's outputs (bytes): the
    I10 and I_body images (1 byte per input each), two per-frame counts, the numpy backend's float
    drive (8 bytes per input), the bit-packed display copy of I0 and the (T, n) traces the backends
    return (4 float64/bool arrays)."""
    return 10 * cfg.n_inputs + 16 + 32 * cfg.n_neurons + _preview_bytes(cfg)


def _preview_shape(cfg: ModelConfig, w: int, h: int) -> tuple[int, int]:
    pp = preview_pool(cfg.and_block)
    return h // pp, -(-(w // pp) // 8)


def _preview_bytes(cfg: ModelConfig) -> int:
    side = int(round(cfg.n_inputs ** 0.5)) * cfg.and_block     # the ROI's side
    a, b = _preview_shape(cfg, side, side)
    return a * b


class _Frames:
    """The per-frame products, written in place as frame blocks arrive (capacity grows by
    doubling, within the memory budget); frames no block covers stay zero, so a gap of empty time
    costs neither framing nor pooling work."""

    def __init__(self, cfg: ModelConfig, w: int, h: int, source: str, window_us: int):
        self.cfg, self.source, self.window_us = cfg, source, window_us
        self.shape = (h // cfg.and_block, w // cfg.and_block)
        self.per_frame = frame_bytes(cfg)
        self.cap = 0
        self.used = 0
        self.i10 = np.zeros((0,) + self.shape, bool)
        self.body = np.zeros((0,) + self.shape, bool)
        self.i0_lit = np.zeros(0, np.int64)
        self.events = np.zeros(0, np.int64)
        self.preview = np.zeros((0,) + _preview_shape(cfg, w, h), np.uint8)

    def max_frames(self) -> int:
        from neuromap import memory

        return max(memory.limit() // self.per_frame, 1)

    def refuse(self, need: int, index: int, t: int):
        from neuromap import memory

        memory.check(need * self.per_frame, f"{self.source}: event {index} at t = {t} us lies in frame {need - 1:,} "
                                            f"({self.window_us / 1000:g} ms frames from t = 0), so its frames")

    def reserve(self, need: int) -> None:
        if need <= self.cap:
            return
        new = max(need, min(2 * self.cap, self.max_frames() - self.cap))
        arrays = []
        for old in (self.i10, self.body, self.i0_lit, self.events, self.preview):
            a = np.zeros((new,) + old.shape[1:], old.dtype)
            a[:self.used] = old[:self.used]
            arrays.append(a)
        self.i10, self.body, self.i0_lit, self.events, self.preview = arrays
        self.cap = new

    def put(self, start: int, frames: np.ndarray) -> None:
        cfg = self.cfg
        k = start + len(frames)
        self.reserve(k)
        self.i0_lit[start:k] = frames.reshape(len(frames), -1).sum(axis=1)
        self.i10[start:k] = andpool(frames, cfg.and_block, cfg.and_fraction)
        self.body[start:k] = orpool(andpool(frames, cfg.body_and_block, cfg.and_fraction), cfg.body_or_block)
        self.preview[start:k] = np.packbits(orpool(frames, preview_pool(cfg.and_block)), axis=-1)
        self.used = max(self.used, k)

    def count(self, k: np.ndarray) -> None:
        if k.size:
            k0 = int(k[0])
            c = np.bincount(k - k0)
            self.events[k0:k0 + c.size] += c
            self.used = max(self.used, k0 + c.size)


def preprocess_chunks(chunks, sensor_size, cfg: ModelConfig, roi, *, duration_us: int | None = None,
                      progress=None, source: str = "recording") -> Preprocessed:
    """Frame a stream of time-sorted event ``chunks`` (one frame per ``cfg.dt`` from t = 0),
    crop to ``roi``, pool and count, holding at most one block of 600x600 frames at a time.
    ``duration_us`` (if known) fixes the number of frames; else it is read off the last event.

    Memory: the per-frame products (:func:`frame_bytes` each) are checked against the memory
    budget (:mod:`neuromap.memory`) before they are allocated; an event whose frame index would
    exceed it is refused with a :class:`UserError` naming the event."""
    from neuromap.frames.binning import FrameStream

    roi = _check_roi(roi, sensor_size, cfg)
    x0, y0, w, h = roi
    win = int(round(cfg.dt * 1e6))
    T = None if duration_us is None else n_frames(duration_us, win)
    out = _Frames(cfg, w, h, source, win)
    if T is not None:
        from neuromap import memory

        memory.check(T * out.per_frame, f"{source}: its stored duration of {duration_us} us ({T:,} frames)")
    stream = FrameStream(sensor_size, win, roi, num_frames=T, block_frames=BLOCK_FRAMES, skip_empty=True)
    n_events, last_t = 0, -1
    cap_frames = out.max_frames()
    for chunk in chunks:
        if not chunk.size:
            continue
        t = chunk["t"]
        last_t = int(t[-1])
        if T is None and last_t // win >= cap_frames:   # sorted chunks: t[-1] is the latest
            j = int(np.searchsorted(t, cap_frames * win))
            out.refuse(int(t[j]) // win + 1, n_events + j, int(t[j]))
        n_events += int(chunk.size)
        kmax = last_t // win + 1
        out.reserve(kmax if T is None else min(kmax, T))
        inside = (chunk["x"] >= x0) & (chunk["x"] < x0 + w) & (chunk["y"] >= y0) & (chunk["y"] < y0 + h)
        k = t[inside] // win
        if T is not None:
            k = k[k < T]
        out.count(k)
        for start, frames in stream.push(chunk):
            out.put(start, frames)
            if progress is not None:
                progress(len(frames))
    for start, frames in stream.finish():
        out.put(start, frames)
    if n_events == 0:
        raise UserError("recording holds no events")
    if T is None:
        T = n_frames(last_t + 1, win)
    out.reserve(T)
    return Preprocessed(out.i10[:T], out.body[:T], out.events[:T], out.i0_lit[:T], roi, cfg.dt, n_events,
                        preview=out.preview[:T])


def _array_chunks(events: np.ndarray, n: int = 1_000_000):
    for i in range(0, len(events), n):
        yield events[i:i + n]


def preprocess(rec: Recording, cfg: ModelConfig, roi=None, *, progress=None) -> Preprocessed:
    """:func:`preprocess_chunks` of an in-memory recording; ``roi`` None = the model's, 'auto' = found."""
    if len(rec) == 0:
        raise UserError(f"{rec.meta.get('source', 'recording')}: recording holds no events")
    roi = cfg.roi if roi is None else roi
    pooling = {}
    if roi == "auto":
        from neuromap.frames.roi import activity_map

        roi, pooling = auto_window(activity_map(rec.events, rec.sensor_size, int(round(cfg.dt * 1e6))),
                                   rec.sensor_size, cfg)
        cfg = cfg.replace(roi=roi, **pooling)   # (the model's own ROI need not fit the block chosen here)
    pre = preprocess_chunks(_array_chunks(rec.events), rec.sensor_size, cfg, roi, duration_us=rec.duration_us,
                            progress=progress)
    pre.pooling = pooling
    return pre


def auto_window(activity, sensor_size, cfg: ModelConfig) -> tuple[tuple, dict]:
    """The 'auto' region of interest and (with ``cfg.auto_pool``) the pooling it needs: ROI side
    and Andpool block from the robot's extent so that I10 stays ``input_side`` square
    (:func:`neuromap.frames.roi.pooling_for_extent`); without auto_pool the model's roi_size and
    and_block (pooling = {})."""
    from neuromap.frames.roi import activity_extent, auto_roi_from_activity, pooling_for_extent

    pooling = {}
    size, block = cfg.roi_size, cfg.and_block
    if cfg.auto_pool:
        pooling = pooling_for_extent(activity_extent(activity, sensor_size), sensor_size, cfg.input_side,
                                     cfg.and_block)
        size, block = pooling["roi_size"], pooling["and_block"]
    return auto_roi_from_activity(activity, sensor_size, size, block), pooling


def preprocess_path(path, cfg: ModelConfig, roi=None, *, chunk_events: int = 1_000_000,
                    progress=None, roi_flag: str | None = None) -> Preprocessed:
    """:func:`preprocess` straight from a file, in chunks: memory stays bounded by a chunk of events
    and a block of frames whatever the recording's size.

    The recording is opened once: its header gives the sensor size, one streaming pass the frames.
    An 'auto' ROI costs one more streaming pass before it (the activity map of the whole recording:
    the ROI must be known before the frames are cropped, and holding uncropped frames or the events
    instead would make memory grow with the recording). ``roi_flag`` (e.g. ``"--roi"``) names where an
    explicit ``roi`` came from: it is checked against the sensor with that name in the message."""
    from neuromap.events.io import open_stream

    roi = cfg.roi if roi is None else roi
    win = int(round(cfg.dt * 1e6))
    pooling = {}
    if roi == "auto":
        from neuromap.frames.roi import ActivityAccumulator

        with open_stream(path, chunk_events) as st:
            acc = ActivityAccumulator(st.sensor_size, win)
            for chunk in st:
                acc.add(chunk)
            roi, pooling = auto_window(acc.map, st.sensor_size, cfg)
        cfg = cfg.replace(roi=roi, **pooling)   # (the model's own ROI need not fit the block chosen here)
    with open_stream(path, chunk_events) as st:
        if roi_flag is not None and roi is not None:
            from neuromap.frames.roi import check_roi

            roi = check_roi(roi, st.sensor_size, cfg.and_block, source=roi_flag)
        try:
            pre = preprocess_chunks(st, st.sensor_size, cfg, roi, duration_us=st.duration_us, progress=progress,
                                    source=str(path))
        except UserError as exc:
            msg = str(exc)
            raise UserError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        pre.meta.update(sensor_size=list(st.sensor_size), format=st.format)
    pre.pooling = pooling
    return pre


def input_frames(rec, cfg: ModelConfig, roi=None, *, roi_flag: str | None = None) -> tuple[np.ndarray, Preprocessed]:
    """(T, N) bool SNN input frames of ``rec`` (a :class:`Recording` or a path) and the full
    :class:`Preprocessed`."""
    pre = preprocess(rec, cfg, roi) if isinstance(rec, Recording) else preprocess_path(rec, cfg, roi,
                                                                                       roi_flag=roi_flag)
    return pre.flat, pre
