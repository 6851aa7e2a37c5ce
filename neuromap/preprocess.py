"""From a recording to what the SNN sees: ROI, 40 ms frames, Andpool, leg-estimator images.

:func:`preprocess_path` streams a file chunk by chunk and :func:`preprocess` an in-memory
recording, both through :func:`preprocess_chunks`, which frames blocks of 32 frames at a time (a
600x600 frame stack is never held whole, nor a list of the blocks of a chunk of events; what it
holds is checked against the memory budget first: :class:`_Frames`) and returns the flattened I10
input frames together with the per-frame activity the energy accounting needs and the I_body
images the leg estimator needs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuromap.config import ModelConfig, window_us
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


def frame_bytes(cfg: ModelConfig, w: int | None = None, h: int | None = None) -> int:
    """Memory one frame of a recording costs from preprocessing to the SNN's outputs (bytes), for a
    ``w`` x ``h`` region (default: the model's ROI side, square): the I10 and I_body images (1 byte
    per input each), two per-frame counts, the numpy backend's float drive (8 bytes per input), the
    bit-packed display copy of I0 and the (T, n) traces the backends return (4 float64/bool
    arrays). :func:`stored_bytes` of it are held from the framing on; the rest by the backend."""
    return stored_bytes(cfg, w, h) + 8 * _inputs(cfg, w, h) + 32 * cfg.n_neurons


def stored_bytes(cfg: ModelConfig, w: int | None = None, h: int | None = None) -> int:
    """What :func:`preprocess_chunks` holds per frame (bytes): I10, I_body, the two counts and the
    display copy of I0 (the :class:`Preprocessed` arrays)."""
    w, h = _side(cfg, w, h)
    a, b = _preview_shape(cfg, w, h)
    return 2 * _inputs(cfg, w, h) + 16 + a * b


def block_bytes(cfg: ModelConfig, w: int, h: int) -> int:
    """What framing holds at once besides the per-frame products (bytes): :data:`BLOCK_FRAMES`
    frames of the ``w`` x ``h`` region pending in the :class:`~neuromap.frames.binning.FrameStream`,
    the copy of them it emits, and their pooled temporaries in :meth:`_Frames.put` (at most one more
    block: I_body's Andpool with a body block of 1 copies the frames)."""
    return 3 * BLOCK_FRAMES * w * h


def _side(cfg: ModelConfig, w, h) -> tuple[int, int]:
    if w is None or h is None:
        side = cfg.roi_side
        return side, side
    return int(w), int(h)


def _inputs(cfg: ModelConfig, w, h) -> int:
    w, h = _side(cfg, w, h)
    return (w // cfg.and_block) * (h // cfg.and_block)


def _preview_shape(cfg: ModelConfig, w: int, h: int) -> tuple[int, int]:
    pp = preview_pool(cfg.and_block)
    return h // pp, -(-(w // pp) // 8)


class _Frames:
    """The per-frame products, written in place as frame blocks arrive (capacity grows by
    doubling, within the memory budget); frames no block covers stay zero, so a gap of empty time
    costs neither framing nor pooling work.

    Memory, all of it checked (:func:`neuromap.memory.check`) before it is allocated: the frame
    blocks of the framing (:func:`block_bytes`) plus, per frame, :func:`frame_bytes` for the frames
    the run will hold. A growth step holds the old and the new arrays at once ((old + new)
    :func:`stored_bytes`), at most the frames the budget leaves room for (``max_frames``); ``total``
    (frames, when the duration is known) caps the capacity; :meth:`trim` gives back the capacity past
    the last frame before the backend allocates its share."""

    def __init__(self, cfg: ModelConfig, w: int, h: int, source: str, window_us: int, total: int | None = None):
        self.cfg, self.source, self.window_us, self.total = cfg, source, window_us, total
        self.shape = (h // cfg.and_block, w // cfg.and_block)
        self.per_frame = frame_bytes(cfg, w, h)
        self.stored = stored_bytes(cfg, w, h)
        self.fixed = block_bytes(cfg, w, h)
        self.cap = 0
        self.used = 0
        self.i10 = np.zeros((0,) + self.shape, bool)
        self.body = np.zeros((0,) + self.shape, bool)
        self.i0_lit = np.zeros(0, np.int64)
        self.events = np.zeros(0, np.int64)
        self.preview = np.zeros((0,) + _preview_shape(cfg, w, h), np.uint8)

    def max_frames(self) -> int:
        from neuromap import memory

        return max((memory.limit() - self.fixed) // self.per_frame, 1)

    def need_bytes(self, frames: int) -> int:
        """Bytes a run of ``frames`` frames holds at its peak (framing blocks and per-frame products)."""
        return self.fixed + int(frames) * self.per_frame

    def refuse(self, need: int, index: int, t: int):
        from neuromap import memory

        memory.check(self.need_bytes(need), f"{self.source}: event {index} at t = {t} us lies in frame {need - 1:,} "
                                            f"({self.window_us / 1000:g} ms frames from t = 0), so its frames")

    def reserve(self, need: int) -> None:
        from neuromap import memory

        if need <= self.cap:
            return
        new = max(need, min(2 * self.cap, self.max_frames() - self.cap))
        if self.total is not None:
            new = max(min(new, self.total), need)
        memory.check(self.fixed + (self.cap + new) * self.stored,
                     f"{self.source}: growing its frames from {self.cap:,} to {new:,}")
        arrays = []
        for old in (self.i10, self.body, self.i0_lit, self.events, self.preview):
            a = np.zeros((new,) + old.shape[1:], old.dtype)
            a[:self.used] = old[:self.used]
            arrays.append(a)
        self.i10, self.body, self.i0_lit, self.events, self.preview = arrays
        self.cap = new

    def trim(self, n: int) -> None:
        """Exactly ``n`` frames (n <= capacity): the capacity past them is given back (in place
        where the arrays own their memory, so no second copy is held)."""
        if n > self.cap:
            self.reserve(n)
        if n == self.cap:
            return
        arrays = []
        for a in (self.i10, self.body, self.i0_lit, self.events, self.preview):
            if a.flags.owndata and a.base is None:
                a.resize((n,) + a.shape[1:], refcheck=False)
            else:  # pragma: no cover - np.zeros arrays own their data
                a = a[:n].copy()
            arrays.append(a)
        self.i10, self.body, self.i0_lit, self.events, self.preview = arrays
        self.cap = n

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

    Memory: what the run will hold, the frame blocks of the framing (:func:`block_bytes`) and the
    per-frame products (:func:`frame_bytes` each), is checked against the memory budget
    (:mod:`neuromap.memory`) before it is allocated, and so is every growth of the per-frame arrays
    (old and new held at once); an event whose frame index would exceed it is refused with a
    :class:`UserError` naming the event. The framing hands over one block at a time
    (:meth:`~neuromap.frames.binning.FrameStream.iter_push`), however many frames a chunk of events
    spans (a recording in ns: 30,000 frames per 1 M-event chunk)."""
    from neuromap.frames.binning import FrameStream

    roi = _check_roi(roi, sensor_size, cfg)
    x0, y0, w, h = roi
    win = window_us(cfg.dt)
    T = None if duration_us is None else n_frames(duration_us, win)
    out = _Frames(cfg, w, h, source, win, T)
    from neuromap import memory

    if T is not None:
        memory.check(out.need_bytes(T), f"{source}: its stored duration of {duration_us} us ({T:,} frames)")
    else:
        memory.check(out.need_bytes(0), f"{source}: framing {w}x{h} px in blocks of {BLOCK_FRAMES} frames")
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
        for start, frames in stream.iter_push(chunk):
            out.put(start, frames)
            if progress is not None:
                progress(len(frames))
            del frames              # one block held at a time (block_bytes), not this one and the next
    for start, frames in stream.iter_finish():
        out.put(start, frames)
        del frames
    if n_events == 0:
        raise UserError("recording holds no events")
    if T is None:
        T = n_frames(last_t + 1, win)
    out.trim(T)
    return Preprocessed(out.i10, out.body, out.events, out.i0_lit, roi, cfg.dt, n_events, preview=out.preview)


def _array_chunks(events: np.ndarray, n: int = 1_000_000):
    for i in range(0, len(events), n):
        yield events[i:i + n]


def preprocess(rec: Recording, cfg: ModelConfig, roi=None, *, progress=None) -> Preprocessed:
    """:func:`preprocess_chunks` of an in-memory recording; ``roi`` None = the model's, 'auto' = found."""
    if len(rec) == 0:
        raise UserError(f"{rec.meta.get('source', 'recording')}: recording holds no events")
    what = _auto_source(roi, cfg)
    roi = cfg.roi if roi is None else roi
    pooling = {}
    if roi == "auto":
        from neuromap import memory
        from neuromap.frames.roi import activity_map, auto_bytes

        W, H = rec.sensor_size
        memory.check(auto_bytes(rec.sensor_size), f"the automatic region of interest of a {W}x{H} sensor")
        roi, pooling = auto_window(activity_map(rec.events, rec.sensor_size, window_us(cfg.dt)),
                                   rec.sensor_size, cfg, what=what)
        cfg = cfg.replace(roi=roi, **pooling)   # (the model's own ROI need not fit the block chosen here)
    pre = preprocess_chunks(_array_chunks(rec.events), rec.sensor_size, cfg, roi, duration_us=rec.duration_us,
                            progress=progress)
    pre.pooling = pooling
    return pre


def _auto_source(roi, cfg: ModelConfig) -> str:
    """What an 'auto' region of interest is called in messages: ``--roi auto`` when it was asked
    for, else the model's default (no ``roi`` given, ``roi = "auto"`` in the model's file)."""
    if roi is not None:
        return "--roi auto"
    return (f'the default region of interest of model "{cfg.name}" (roi = "auto" in its model file; no --roi '
            f"was given)")


def auto_window(activity, sensor_size, cfg: ModelConfig, *, what: str = "--roi auto") -> tuple[tuple, dict]:
    """The 'auto' region of interest and (with ``cfg.auto_pool``) the pooling it needs: ROI side
    and Andpool block from the robot's extent so that I10 stays ``input_side`` square
    (:func:`neuromap.frames.roi.pooling_for_extent`); without auto_pool the model's roi_size and
    and_block (pooling = {}). ``what`` names the auto ROI in an error (:func:`_auto_source`)."""
    from neuromap.frames.roi import activity_extent, auto_roi_from_activity, pooling_for_extent

    pooling = {}
    size, block = cfg.roi_size, cfg.and_block
    if cfg.auto_pool:
        pooling = pooling_for_extent(activity_extent(activity, sensor_size, what=what), sensor_size,
                                     cfg.input_side, cfg.and_block)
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

    what = _auto_source(roi, cfg)
    roi = cfg.roi if roi is None else roi
    win = window_us(cfg.dt)
    pooling = {}
    if roi == "auto":
        from neuromap.frames.roi import ActivityAccumulator

        with open_stream(path, chunk_events) as st:
            acc = ActivityAccumulator(st.sensor_size, win)    # checks the map and its analysis (auto_bytes)
            for chunk in st:
                acc.add(chunk)
            roi, pooling = auto_window(acc.map, st.sensor_size, cfg, what=what)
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
