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

    @property
    def n_frames(self) -> int:
        return len(self.i10)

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


class _Accumulator:
    """Per-frame products collected block by block while a recording streams past."""

    def __init__(self, cfg: ModelConfig):
        self.cfg = cfg
        self.i10, self.body, self.i0_lit, self.preview = [], [], [], []

    def add(self, frames: np.ndarray) -> None:
        cfg = self.cfg
        self.i0_lit.append(frames.reshape(len(frames), -1).sum(axis=1))
        self.i10.append(andpool(frames, cfg.and_block))
        self.body.append(orpool(andpool(frames, cfg.body_and_block), cfg.body_or_block))
        self.preview.append(np.packbits(orpool(frames, preview_pool(cfg.and_block)), axis=-1))


def preprocess_chunks(chunks, sensor_size, cfg: ModelConfig, roi, *, duration_us: int | None = None,
                      progress=None) -> Preprocessed:
    """Frame a stream of time-sorted event ``chunks`` (one frame per ``cfg.dt`` from t = 0),
    crop to ``roi``, pool and count, holding at most one block of 600x600 frames at a time.
    ``duration_us`` (if known) fixes the number of frames; else it is read off the last event."""
    from neuromap.frames.binning import FrameStream

    roi = _check_roi(roi, sensor_size, cfg)
    x0, y0, w, h = roi
    win = int(round(cfg.dt * 1e6))
    T = None if duration_us is None else n_frames(duration_us, win)
    stream = FrameStream(sensor_size, win, roi, num_frames=T, block_frames=BLOCK_FRAMES)
    acc = _Accumulator(cfg)
    counts = np.zeros(0, dtype=np.int64)
    n_events, last_t = 0, -1
    for chunk in chunks:
        if not chunk.size:
            continue
        n_events += int(chunk.size)
        last_t = int(chunk["t"][-1])
        inside = (chunk["x"] >= x0) & (chunk["x"] < x0 + w) & (chunk["y"] >= y0) & (chunk["y"] < y0 + h)
        k = chunk["t"][inside] // win
        if k.size:
            c = np.bincount(k - int(k[0]))
            need = int(k[0]) + c.size
            if need > counts.size:
                counts = np.pad(counts, (0, need - counts.size))
            counts[int(k[0]):need] += c
        for _, frames in stream.push(chunk):
            acc.add(frames)
            if progress is not None:
                progress(len(frames))
    for _, frames in stream.finish():
        acc.add(frames)
    if n_events == 0:
        raise UserError("recording holds no events")
    if T is None:
        T = n_frames(last_t + 1, win)
    i10 = np.concatenate(acc.i10) if acc.i10 else np.zeros((0, h // cfg.and_block, w // cfg.and_block), bool)
    body = np.concatenate(acc.body) if acc.body else np.zeros_like(i10)
    i0_lit = np.concatenate(acc.i0_lit) if acc.i0_lit else np.zeros(0, np.int64)
    pp = preview_pool(cfg.and_block)
    preview = (np.concatenate(acc.preview) if acc.preview
               else np.zeros((0, h // pp, -(-(w // pp) // 8)), np.uint8))
    if len(i10) < T:  # trailing empty frames the stream never saw
        pad = T - len(i10)
        i10 = np.concatenate([i10, np.zeros((pad,) + i10.shape[1:], bool)])
        body = np.concatenate([body, np.zeros((pad,) + body.shape[1:], bool)])
        i0_lit = np.concatenate([i0_lit, np.zeros(pad, np.int64)])
        preview = np.concatenate([preview, np.zeros((pad,) + preview.shape[1:], np.uint8)])
    events_per_frame = np.zeros(T, dtype=np.int64)
    events_per_frame[:min(T, counts.size)] = counts[:T]
    return Preprocessed(i10[:T], body[:T], events_per_frame, i0_lit[:T].astype(np.int64), roi, cfg.dt, n_events,
                        preview=preview[:T])


def _array_chunks(events: np.ndarray, n: int = 1_000_000):
    for i in range(0, len(events), n):
        yield events[i:i + n]


def preprocess(rec: Recording, cfg: ModelConfig, roi=None, *, progress=None) -> Preprocessed:
    """:func:`preprocess_chunks` of an in-memory recording; ``roi`` None = the model's, 'auto' = found."""
    if len(rec) == 0:
        raise UserError(f"{rec.meta.get('source', 'recording')}: recording holds no events")
    roi = cfg.roi if roi is None else roi
    if roi == "auto":
        from neuromap.frames.roi import auto_roi

        roi = auto_roi(rec.events, rec.sensor_size, size=cfg.roi_size, block=cfg.and_block,
                       window_us=int(round(cfg.dt * 1e6)))
    return preprocess_chunks(_array_chunks(rec.events), rec.sensor_size, cfg, roi, duration_us=rec.duration_us,
                             progress=progress)


def preprocess_path(path, cfg: ModelConfig, roi=None, *, chunk_events: int = 1_000_000,
                    progress=None) -> Preprocessed:
    """:func:`preprocess` straight from a file, in chunks: memory stays bounded by a chunk of events
    and a block of frames whatever the recording's size ('auto' ROI costs one extra pass)."""
    from neuromap.events.io import open_stream

    roi = cfg.roi if roi is None else roi
    win = int(round(cfg.dt * 1e6))
    if roi == "auto":
        from neuromap.frames.roi import ActivityAccumulator, auto_roi_from_activity

        with open_stream(path, chunk_events) as st:
            acc = ActivityAccumulator(st.sensor_size, win)
            for chunk in st:
                acc.add(chunk)
            roi = auto_roi_from_activity(acc.map, st.sensor_size, cfg.roi_size, cfg.and_block)
    with open_stream(path, chunk_events) as st:
        try:
            pre = preprocess_chunks(st, st.sensor_size, cfg, roi, duration_us=st.duration_us, progress=progress)
        except UserError as exc:
            msg = str(exc)
            raise UserError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        pre.meta.update(sensor_size=list(st.sensor_size), format=st.format)
    return pre


def input_frames(rec, cfg: ModelConfig, roi=None) -> tuple[np.ndarray, Preprocessed]:
    """(T, N) bool SNN input frames of ``rec`` (a :class:`Recording` or a path) and the full
    :class:`Preprocessed`."""
    pre = preprocess(rec, cfg, roi) if isinstance(rec, Recording) else preprocess_path(rec, cfg, roi)
    return pre.flat, pre
