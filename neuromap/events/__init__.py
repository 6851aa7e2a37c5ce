"""One event representation used everywhere.

An event stream is a numpy structured array of dtype :data:`EVENT_DTYPE`::

    t : int64   timestamp in microseconds, t >= 0, non-decreasing
    x : uint16  column, 0 <= x < width
    y : uint16  row,    0 <= y < height
    p : int8    polarity, 1 (ON) or 0 (OFF)

aligned as a C struct: t at byte 0, x at 8, y at 10, p at 12, 16 bytes an event (3 of them
padding). That is the layout of expelliarmus' ``event_t``; neuromap's decoding kernels write a
record as two 8-byte words (t; then x | y << 16 | p << 32), and an 8-byte timestamp never
straddles a cache line. The
padding bytes hold whatever the array's memory held: compare event arrays field by field
(``np.array_equal``), not by their bytes.

A :class:`Recording` pairs the array with its ``sensor_size = (width, height)``. Readers accept
polarity as 0/1 or -1/+1 and normalise it to 0/1 with :func:`make_events`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuromap.errors import UserError

EVENT_DTYPE = np.dtype([("t", np.int64), ("x", np.uint16), ("y", np.uint16), ("p", np.int8)], align=True)

#: The same 16 bytes as one opaque record: what event arrays are copied as (:func:`copy_events`).
_RAW = np.dtype((np.void, EVENT_DTYPE.itemsize))

#: CeleX-5 (the paper's sensor), width x height.
CELEX5_SENSOR = (1280, 800)


def copy_events(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[:] = src`` for EVENT_DTYPE arrays of one length, as a copy of bytes.

    Why: numpy copies an aligned structured dtype with padding field by field; measured (numpy
    1.26, 1 M events, this project's 2-core machine): ``b[:] = a`` 7.2 ms and ``a.copy()`` 8.6 ms,
    against 0.4-0.6 ms for the same bytes as 16-byte records (2026-12-25)."""
    dst.view(_RAW)[...] = src.view(_RAW)


def concat_events(parts) -> np.ndarray:
    """``np.concatenate(parts)`` for EVENT_DTYPE arrays, copied as bytes (:func:`copy_events`)."""
    out = np.empty(sum(len(a) for a in parts), EVENT_DTYPE)
    k = 0
    for a in parts:
        copy_events(out[k:k + len(a)], a)
        k += len(a)
    return out


def clone_events(a: np.ndarray) -> np.ndarray:
    """``a.copy()`` for an EVENT_DTYPE array, copied as bytes (:func:`copy_events`)."""
    out = np.empty(len(a), EVENT_DTYPE)
    copy_events(out, a)
    return out


def make_events(t, x, y, p, *, source: str = "events") -> np.ndarray:
    """Build an :data:`EVENT_DTYPE` array from four 1-D sequences, checking types and values.

    ``p`` may be boolean, 0/1 or -1/+1; it is stored as 0/1. Raises :class:`UserError` naming
    ``source`` when the arrays do not line up or hold non-integral values.
    """
    arrays = {}
    for name, a in (("t", t), ("x", x), ("y", y), ("p", p)):
        a = np.asarray(a)
        if a.ndim != 1:
            raise UserError(f"{source}: field {name!r} must be 1-D, got shape {a.shape}")
        if a.dtype.kind not in "biu":
            if a.dtype.kind == "f" and a.size and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            elif a.dtype.kind == "f" and a.size == 0:
                a = a.astype(np.int64)
            else:
                raise UserError(f"{source}: field {name!r} must hold integers, got dtype {a.dtype}")
        arrays[name] = a
    n = {len(a) for a in arrays.values()}
    if len(n) != 1:
        raise UserError(f"{source}: fields t, x, y, p have different lengths {sorted(n)}")
    for name in ("x", "y"):
        a = arrays[name]
        if a.size and (a.min() < 0 or a.max() > np.iinfo(np.uint16).max):
            raise UserError(f"{source}: coordinate {name} outside 0..65535")
    p = arrays["p"].astype(np.int64)
    if p.size and not np.isin(p, (-1, 0, 1)).all():
        raise UserError(f"{source}: polarity must be 0/1 or -1/+1, found {np.unique(p)[:5].tolist()}")
    ev = np.empty(len(arrays["t"]), dtype=EVENT_DTYPE)
    ev["t"] = arrays["t"]
    ev["x"] = arrays["x"]
    ev["y"] = arrays["y"]
    ev["p"] = (p > 0).astype(np.int8)
    return ev


def validate_events(events: np.ndarray, sensor_size: tuple[int, int], *, source: str = "events",
                    allow_empty: bool = True) -> None:
    """Raise :class:`UserError` unless ``events`` is a valid stream for ``sensor_size``.

    Checks dtype, non-negative and non-decreasing timestamps, coordinates inside the sensor and
    polarity in {0, 1}.
    """
    if not isinstance(events, np.ndarray) or events.dtype != EVENT_DTYPE:
        got = getattr(events, "dtype", type(events).__name__)
        raise UserError(f"{source}: events must have dtype {EVENT_DTYPE.descr}, got {got}")
    w, h = _check_sensor(sensor_size, source)
    if events.size == 0:
        if not allow_empty:
            raise UserError(f"{source}: recording holds no events")
        return
    t = events["t"]
    if t[0] < 0 or t.min() < 0:
        raise UserError(f"{source}: negative timestamp {int(t.min())} us")
    bad = np.flatnonzero(np.diff(t) < 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise UserError(f"{source}: timestamps decrease at event {i} ({int(t[i - 1])} -> {int(t[i])} us)")
    if events["x"].max() >= w or events["y"].max() >= h:
        i = int(np.flatnonzero((events["x"] >= w) | (events["y"] >= h))[0])
        raise UserError(f"{source}: event {i} at (x={int(events['x'][i])}, y={int(events['y'][i])}) "
                        f"is outside the {w}x{h} sensor")
    if not np.isin(events["p"], (0, 1)).all():
        raise UserError(f"{source}: polarity must be 0 or 1 after normalisation")


def _check_sensor(sensor_size, source: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in sensor_size)
    except (TypeError, ValueError):
        raise UserError(f"{source}: sensor_size must be [width, height], got {sensor_size!r}") from None
    if w <= 0 or h <= 0 or w > 65536 or h > 65536:
        raise UserError(f"{source}: sensor_size {w}x{h} is not a valid sensor")
    return w, h


def sort_events(events: np.ndarray) -> np.ndarray:
    """Return ``events`` sorted by time (stable, so same-time events keep their order)."""
    return events[np.argsort(events["t"], kind="stable")]


@dataclass
class Recording:
    """An event stream with its sensor geometry and optional per-recording metadata.

    ``duration_us`` is the length of the recording measured from t = 0 (frames are counted from
    t = 0, not from the first event); it defaults to the last timestamp + 1.
    """

    events: np.ndarray
    sensor_size: tuple[int, int] = CELEX5_SENSOR
    duration_us: int | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.sensor_size = _check_sensor(self.sensor_size, self.meta.get("source", "recording"))
        if self.duration_us is None:
            self.duration_us = int(self.events["t"][-1]) + 1 if self.events.size else 0
        self.duration_us = int(self.duration_us)

    def validate(self, *, allow_empty: bool = False) -> "Recording":
        validate_events(self.events, self.sensor_size, source=self.meta.get("source", "recording"),
                        allow_empty=allow_empty)
        if self.events.size and self.duration_us <= int(self.events["t"][-1]):
            raise UserError(f"{self.meta.get('source', 'recording')}: duration {self.duration_us} us ends "
                            f"before the last event")
        return self

    @property
    def width(self) -> int:
        return self.sensor_size[0]

    @property
    def height(self) -> int:
        return self.sensor_size[1]

    def __len__(self) -> int:
        return int(self.events.size)
