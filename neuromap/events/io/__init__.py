"""Reading and writing event recordings: one registry, one module per file format.

Formats (extension -> module; the library that does the decoding):

==========  =====================  ==============================================  ===========
format      extensions             reader / writer                                 sensor from
==========  =====================  ==============================================  ===========
npz         .npz                   numpy (zip members streamed)  / numpy           ``sensor_size``
csv         .csv                   numba parser (neuromap's own  / plain text      ``# sensor_size=`` line
                                   rows), pyarrow, pandas
hdf5        .h5 .hdf5 .hdf         h5py (sandboxed): ``events/   / h5py (plain    attrs / ``geometry``
                                   {t,x,y,p}`` or ``CD/events``    or Metavision)
aedat4      .aedat4                numba kernels (neuromap's     / dv-processing   stream info
                                   own, LZ4 or none), ``aedat``
                                   (sandboxed: Zstandard, other)
dat         .dat                   numba kernel (neuromap's own, / expelliarmus    ``% Width/Height``
                                   in process)
raw         .raw  (EVT2, EVT3)     numba kernels (neuromap's     / expelliarmus    ``% geometry`` /
                                   own, in process)                (EVT2 only)     ``% format``
==========  =====================  ==============================================  ===========

The extension picks the format and the file's own header confirms it (magic bytes, header lines,
HDF5 layout); a file whose header says it is something else is refused with a message naming what
it looks like. The native decoders (``aedat``, for Zstandard AEDAT4 and the files neuromap's
kernel does not parse, and HDF5 under h5py) abort the interpreter or loop forever on some damaged
files, so they run in a disposable child process (:mod:`neuromap.events.io._sandbox`), which hands
the events over in shared memory (HDF5 decodes straight into it); numpy (npz), the CSV readers and
neuromap's DAT, EVT 2.0, EVT 3.0 and AEDAT4 kernels (:mod:`neuromap.events.io._dat_kernel`,
:mod:`~neuromap.events.io._evt2_kernel`, :mod:`~neuromap.events.io._evt3_kernel`,
:mod:`~neuromap.events.io._aedat4_kernel`; their checked chunks: :mod:`neuromap.events.io._lend`)
run in process. neuromap's own writers store
the event count in the file (header line, stream attribute, CSV comment), so that a file cut at a
record boundary is reported as truncated; for other files such a cut cannot be seen.

Public API::

    read_recording(path)                      -> Recording (whole file, validated)
    iter_chunks(path, chunk_events=1_000_000) -> iterator of EVENT_DTYPE arrays (validated)
    open_stream(path, chunk_events=...)       -> EventStream (.sensor_size, .duration_us, iterable)
    probe(path)                               -> dict (format, sensor_size, n_events, t_first, ...)
    write_recording(rec, path)                -> Path (atomic)
    write_chunks(path, chunks, sensor_size, duration_us=None) -> Path (atomic, streaming where
                                                 the format allows: hdf5, csv, aedat4)

Every problem with an input file raises :class:`~neuromap.errors.UserError` naming the file: an
empty or truncated file, wrong magic, garbage with a known extension, missing fields, non-numeric
values, coordinates outside the sensor, negative timestamps, no events, and timestamps that go
backwards. Whatever a library raises is caught and reworded; nothing else escapes.

**Unsorted timestamps are refused, not sorted.** Decreasing timestamps in an event file are a sign
of damage or of a broken encoder far more often than of a harmless reordering (the expelliarmus
EVT3 writer, for one, produces them), sorting would hide that; and a recording larger than memory
cannot be sorted while it streams, so sorting would make ``read_recording`` and ``iter_chunks``
disagree. The error names the first event whose timestamp decreases; re-save the recording
sorted (``neuromap.events.sort_events``) if the order really is meaningless. This matches
:func:`neuromap.events.validate_events`. (DAT stores 32-bit timestamps that the decoder unwraps,
so there a decrease reads as a forward jump of about 2**32 us: a jump of 2**31 us or more between
consecutive events is refused as "not time-sorted" too.)

**Wall-clock timestamps.** Frames are counted from t = 0 (docs/design.md sec. 5), but cameras often
stamp events with microseconds since 1970 (DV's AEDAT4, ROS conversions). When the first event of a
file without a stored neuromap duration is at or after 2**40 us (12.7 days), every timestamp is
shifted so that the first event is at t = 0, and the shift is kept in ``meta["t_origin_us"]``.
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Optional

import numpy as np

from neuromap.errors import UserError
from neuromap.events import (CELEX5_SENSOR, EVENT_DTYPE, Recording, _check_sensor, clone_events, concat_events,
                             copy_events, make_events)
from neuromap.atomic import atomic_path
from neuromap.events.io._buffers import ChunkPool
from neuromap.events.io._lend import Batch, check_in_place

#: First timestamps at or above this are taken as wall-clock time and shifted to start at 0.
EPOCH_SHIFT_US = 2 ** 40
#: No recording spans this long (2**40 us = 12.7 days) from its time origin: a later timestamp is
#: a corrupt value and is refused (naming the event) before anything is sized by it.
MAX_SPAN_US = 2 ** 40
#: Default number of events per chunk for :func:`iter_chunks`.
DEFAULT_CHUNK_EVENTS = 1_000_000
#: How many bytes of a file's start are handed to the format sniffers.
HEAD_BYTES = 4096


def code_fingerprint() -> str:
    """A hash of this package's reader sources as they are on disk now ("" if unreadable)."""
    import hashlib

    h = hashlib.sha256()
    d = Path(__file__).resolve().parent
    try:
        for f in sorted(d.glob("*.py")):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    except OSError:  # pragma: no cover
        return ""
    return h.hexdigest()[:16]


#: The reader sources as they were when this process imported the registry. The format modules
#: (and, in the decoder process, the decoders) are imported later, on first use: were the sources
#: changed in between (code updated under a long-running sweep), old and new code would be mixed
#: (the likely cause of an intermittent "cannot read hdf5 file (AttributeError: 'tuple' object has
#: no attribute 'dtype')" in a sweep while code was being landed: a registry from before the column
#: hand-over with readers from after it; the same mix in the decoder process was reproduced), so
#: both refuse to start instead (:func:`_load_builtin`, the decoder zygote).
CODE_FINGERPRINT = code_fingerprint()


class CodeChangedError(UserError):
    """neuromap's reader sources changed on disk while this process was running."""


@dataclass
class Source:
    """An opened recording file, before validation (what a format's ``open`` returns).

    ``chunks(n)`` yields EVENT_DTYPE arrays in file order (any sizes), or tuples of four 1-D integer
    columns ``(t, x, y, p)`` (which may be views of a buffer the reader reuses once the next chunk
    is asked for: the registry packs them into EVENT_DTYPE and validates them in one pass), or
    :class:`~neuromap.events.io._lend.Batch` objects (a chunk the reader checked while decoding
    it: one that fills one output chunk is yielded as it is once its ends are checked, no copy;
    any other is packed from its ``cols``); the registry validates, shifts and re-batches them. ``quick()`` may return a dict with ``n_events``, ``t_first`` and
    ``t_last`` read cheaply (headers, dataset shapes, first/last element), and ``xy_first``,
    ``xy_last`` where it reads those (checked against the sensor); None means "stream it".
    ``close()`` releases what ``open`` acquired (a decoder process, a file handle).
    """

    format: str
    path: Path
    sensor_size: tuple[int, int]
    chunks: Callable[[int], Iterator[np.ndarray]]
    sensor_from_file: bool = True
    duration_us: Optional[int] = None     # stored in the file by neuromap (or another writer)
    meta: dict = field(default_factory=dict)
    quick: Optional[Callable[[], Optional[dict]]] = None
    close: Callable[[], None] = lambda: None
    #: consecutive-timestamp jump that means "decreasing timestamp, unwrapped by the decoder"
    max_gap_us: Optional[int] = None
    #: event count the file's header promises (neuromap's writers store it), to catch truncation
    #: at a record boundary, which formats without a count cannot show
    n_events_stored: Optional[int] = None


@dataclass(frozen=True)
class Format:
    """A file format: extensions, an ``open(path) -> Source``, a ``sniff(head_bytes) -> bool``
    confirming the file's own header (``why_not(head_bytes)``: what is wrong with a head it
    refused, in words, or None for the generic message), and optional writers."""

    name: str
    extensions: tuple[str, ...]
    open: Callable[[Path], Source]
    write: Optional[Callable[[Recording, Path], None]] = None
    sniff: Optional[Callable[[bytes], bool]] = None
    write_stream: Optional[Callable[[Path, Iterable[np.ndarray], tuple[int, int], Optional[int]], None]] = None
    description: str = ""
    why_not: Optional[Callable[[bytes], Optional[str]]] = None

    def read(self, path: str | os.PathLike) -> Recording:
        """The whole recording (validated); same as :func:`read_recording`."""
        return read_recording(path)


_FORMATS: dict[str, Format] = {}
_BY_NAME: dict[str, Format] = {}


def register(fmt: Format) -> Format:
    for ext in fmt.extensions:
        _FORMATS[ext.lower()] = fmt
    _BY_NAME[fmt.name] = fmt
    return fmt


def formats() -> dict[str, Format]:
    """Extension -> format, for every registered format."""
    _load_builtin()
    return dict(_FORMATS)


def format_for(path: str | os.PathLike) -> Format:
    _load_builtin()
    name = Path(path).name.lower()
    # longest extension first, so ".truth.json"-style double suffixes could be added later
    for ext in sorted(_FORMATS, key=len, reverse=True):
        if name.endswith(ext):
            return _FORMATS[ext]
    known = ", ".join(sorted(_FORMATS))
    raise UserError(f"{path}: unknown recording format (known extensions: {known})")


# ------------------------------------------------------------------------------------ opening
def _read_head(path: Path) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(HEAD_BYTES)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None


def _open_source(path: str | os.PathLike) -> tuple[Format, Source]:
    path = Path(path)
    fmt = format_for(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if not path.is_file():
        raise UserError(f"{path}: not a file")
    head = _read_head(path)
    if not head:
        raise UserError(f"{path}: empty file (0 bytes)")
    if fmt.sniff is not None and not _safe_sniff(fmt, head):
        others = [f.name for f in dict.fromkeys(_FORMATS.values()) if f is not fmt and _safe_sniff(f, head)]
        hint = f"; its header looks like {others[0]}" if others else ""
        why = None if others or fmt.why_not is None else fmt.why_not(head)
        if why:
            raise UserError(f"{path}: {why}")
        raise UserError(f"{path}: not a valid {fmt.name} file (wrong magic/header for {fmt.description or fmt.name}{hint})")
    with reworded(path, fmt.name):
        src = fmt.open(path)
    src.meta.setdefault("source", str(path))
    src.meta.setdefault("format", fmt.name)
    src.sensor_size = _check_sensor(src.sensor_size, str(path))
    return fmt, src


def _safe_sniff(fmt: Format, head: bytes) -> bool:
    try:
        return bool(fmt.sniff(head))
    except Exception:  # a sniffer is a heuristic; it must never be the thing that fails
        return False


class reworded:
    """Context manager: any exception but UserError becomes a one-line UserError naming the file."""

    def __init__(self, path, fmt_name: str):
        self.path, self.fmt_name = path, fmt_name

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc is None or isinstance(exc, (UserError, KeyboardInterrupt, SystemExit, GeneratorExit)):
            return False
        raise UserError(f"{self.path}: cannot read {self.fmt_name} file ({describe(exc)})") from None


def describe(exc: BaseException) -> str:
    """``Type: first line of the message``, short."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if len(text) > 200:
        text = text[:200] + "..."
    if isinstance(exc, MemoryError):
        return "out of memory while decoding: the file's sizes are implausible"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# ------------------------------------------------------------------------------ read options
class SensorWarning(UserWarning):
    """The file does not give its sensor size; it was taken from the events. Issued once the
    recording has been read without a problem (:class:`EventStream`): a file refused for another
    reason gets its one error, not a warning about a sensor size nothing will use."""


@dataclass(frozen=True)
class ReadOptions:
    """How recordings are read where the caller does not say: ``sensor`` (``--sensor WxH``)
    overrides the file's geometry; ``t0`` is ``"zero"`` (frames from t = 0, the contract) or
    ``"first"`` (``--t0 first``: every timestamp is shifted so that the first event is at 0)."""

    sensor: Optional[tuple[int, int]] = None
    t0: str = "zero"


_OPTIONS: contextvars.ContextVar = contextvars.ContextVar("neuromap_read_options", default=ReadOptions())


def parse_sensor(text, *, flag: str = "--sensor") -> tuple[int, int]:
    """``'640x480'`` -> (640, 480), checked like a file's sensor size."""
    if isinstance(text, (tuple, list)):
        return _check_sensor(text, flag)
    parts = str(text).lower().replace(",", "x").split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise UserError(f"{flag}: expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    return _check_sensor((int(parts[0]), int(parts[1])), flag)


def _check_t0(t0) -> str:
    if t0 not in ("zero", "first"):
        raise UserError(f"--t0: expected 'zero' (frames from t = 0) or 'first' (from the first event), got {t0!r}")
    return t0


@contextlib.contextmanager
def read_options(sensor=None, t0: str = "zero"):
    """Within the block, recordings are read with these :class:`ReadOptions` by default (the
    command line sets them from ``--sensor`` and ``--t0``)."""
    opts = ReadOptions(None if sensor is None else parse_sensor(sensor), _check_t0(t0))
    token = _OPTIONS.set(opts)
    try:
        yield opts
    finally:
        _OPTIONS.reset(token)


def _span_error(path, index: int, t: int) -> UserError:
    days = t / 86_400e6
    when = f"{days / 365.25:,.0f} years" if days > 3 * 365.25 else f"{days:,.1f} days"
    return UserError(f"{path}: event {index} has timestamp {t} us, {when} after the time origin: no recording "
                     f"spans 2**40 us (12.7 days), so the timestamp is corrupt (for a recording that starts "
                     f"late, frame from its first event with --t0 first)")


def _scan_extent(src: Source, path) -> tuple[int, int, int]:
    """(largest x, largest y, events) of a source, streamed (for a sensor size from the data)."""
    mx = my = -1
    n = 0
    with reworded(path, src.format):
        try:
            for raw in src.chunks(DEFAULT_CHUNK_EVENTS):
                raw = raw.cols if isinstance(raw, Batch) else raw
                x, y = (raw[1], raw[2]) if isinstance(raw, tuple) else (raw["x"], raw["y"])
                if len(x):
                    _check_coordinates(path, n, x, y)
                    mx = max(mx, int(x.max()))
                    my = max(my, int(y.max()))
                    n += len(x)
        finally:
            src.close()
    return mx, my, n


def _check_coordinates(path, offset: int, x, y) -> None:
    """Refuse a coordinate no sensor has (before a sensor size is made of it), naming the event."""
    for name, a in (("x", x), ("y", y)):
        if a.min() < 0 or a.max() > 65535:
            j = int(np.argmax((a < 0) | (a > 65535)))
            raise UserError(f"{path}: event {offset + j} has {name} = {a[j].item()}: coordinate {name} outside "
                            f"0..65535 (the largest sensor neuromap reads is 65536x65536)")


# ---------------------------------------------------------------------------------- streaming
class EventStream:
    """A recording read chunk by chunk: ``sensor_size``, ``format``, ``meta`` and the stored
    ``duration_us`` (None if the file stores none; after iteration it holds the duration the
    recording has: the stored one or last timestamp + 1). Iterate once for validated chunks.

    ``sensor`` (W, H) overrides the file's geometry; a file that gives none gets the smallest
    known sensor that holds its events (one extra pass; a :class:`SensorWarning` says so, when the
    stream has been read to its end without an error, or is closed without one after a partial
    read; a stream that fails drops it).
    ``t0="first"`` shifts every timestamp so that the first event is at 0 (the shift is kept in
    ``meta["t_origin_us"]``). Both default to the :func:`read_options` in force.
    ``sensor_source`` says where the sensor size came from ("file", "--sensor" or "events")."""

    def __init__(self, path, chunk_events: int = DEFAULT_CHUNK_EVENTS, *, allow_empty: bool = False,
                 sensor=None, t0: Optional[str] = None):
        chunk_events = int(chunk_events)
        if chunk_events < 1:
            raise UserError(f"chunk_events must be >= 1, got {chunk_events}")
        opts = _OPTIONS.get()
        sensor = opts.sensor if sensor is None else parse_sensor(sensor)
        self.t0 = _check_t0(opts.t0 if t0 is None else t0)
        self.path = Path(path)
        self._fmt, self._src = _open_source(self.path)
        self.format = self._fmt.name
        self.sensor_source = "file" if self._src.sensor_from_file else "events"
        if sensor is not None:
            self._src.sensor_size = sensor
            self.sensor_source = "--sensor"
        elif not self._src.sensor_from_file:
            self._sensor_from_events()
        self.sensor_size = self._src.sensor_size
        self.duration_us = self._src.duration_us
        if self.duration_us is not None and self.t0 == "zero" and self.duration_us > MAX_SPAN_US:
            self._src.close()
            raise UserError(f"{self.path}: stored duration {self.duration_us} us is longer than any recording "
                            f"(2**40 us = 12.7 days); the file is damaged")
        self.meta = dict(self._src.meta)
        self.meta["sensor_source"] = self.sensor_source
        self.chunk_events = chunk_events
        self.allow_empty = allow_empty
        self.n_events = 0
        self._failed = False
        self.t_first: Optional[int] = None
        self.t_last: Optional[int] = None
        self._used = False

    #: The :class:`SensorWarning` held until the stream is read (None: none to give).
    _note: Optional[str] = None

    def _sensor_from_events(self) -> None:
        from neuromap.events.io import cameras

        mx, my, n = _scan_extent(self._src, self.path)
        self._fmt, self._src = _open_source(self.path)
        if n == 0:
            return
        name, size = cameras.smallest_holding(mx + 1, my + 1)
        self._src.sensor_size = _check_sensor(size, str(self.path))
        what = f"the smallest known sensor ({name})" if name else "their extent"
        note = (f"{self.path}: the file does not give its sensor size; taking {size[0]}x{size[1]} from the "
                f"events (largest x {mx}, y {my}: {what}); give --sensor WxH if the camera differs")
        self._src.meta["sensor_note"] = f"from the events: {what}"
        self._note = note   # given once the events have been read without a problem (_give_note)

    def _give_note(self) -> None:
        """Issue the held :class:`SensorWarning` (once; never after the stream failed)."""
        note, self._note = self._note, None
        if note is not None and not self._failed:
            warnings.warn(note, SensorWarning, stacklevel=2)

    def _fail(self) -> None:
        self._failed = True
        self._note = None

    def __iter__(self) -> Iterator[np.ndarray]:
        if self._used:
            raise UserError(f"{self.path}: an EventStream can be iterated only once")
        self._used = True
        return self._run()

    def close(self) -> None:
        self._src.close()
        self._give_note()

    def __enter__(self) -> "EventStream":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:   # the reader or its caller failed: the note would be a second line
            self._fail()
        self.close()

    def _run(self) -> Iterator[np.ndarray]:
        src, path = self._src, self.path
        W, H = self.sensor_size
        last_t = None
        shift = 0
        pending: list[np.ndarray] = []      # EVENT_DTYPE arrays from the reader, not yet yielded
        n_pending = 0
        cur, fill = None, 0                 # or: the output chunk columns are packed into
        n = self.chunk_events
        pool = ChunkPool(n)
        ok = False
        try:
            with reworded(path, self.format):
                for raw in src.chunks(n):
                    batch = raw if isinstance(raw, Batch) else None
                    cols = raw if isinstance(raw, tuple) else (batch.cols if batch is not None else None)
                    if cols is None and raw.dtype != EVENT_DTYPE:
                        raise UserError(f"{path}: internal: reader returned dtype {raw.dtype}")
                    size = len(cols[0]) if cols is not None else raw.size
                    if not size:
                        continue
                    if last_t is None:
                        first = int(cols[0][0] if cols is not None else raw["t"][0])
                        if first > 0 and (self.t0 == "first" or (src.duration_us is None and first >= EPOCH_SHIFT_US)):
                            shift = first
                            self.meta["t_origin_us"] = shift
                            if self.duration_us is not None:
                                self.duration_us -= shift
                    if (batch is not None and cur is None and not pending and size == n
                            and check_in_place(batch.rows, shift, last_t, W, H, src.max_gap_us, MAX_SPAN_US,
                                               checked=batch.checked)):
                        # a reader's own checked chunk, of one chunk's size: its ends checked and
                        # handed on as it is (no copy)
                        out = batch.rows
                        batch = cols = raw = None
                        if shift:
                            out["t"] -= shift
                        last_t = self._accept(out, last_t, shift)
                        yield out
                        del out
                        continue
                    if cols is not None:
                        # columns (views the reader may reuse): packed and checked in one pass
                        # straight into the output chunk, which is yielded once full
                        if pending:        # after arrays (fewer than n events): they come first
                            cur, fill = pool.take(), n_pending
                            copy_events(cur[:fill], pending[0] if len(pending) == 1 else concat_events(pending))
                            pending, n_pending = [], 0
                        j = 0
                        while j < size:
                            if cur is None:
                                cur, fill = pool.take(), 0
                            k = min(n - fill, size - j)
                            part = cur[fill:fill + k]
                            _pack_checked(tuple(c[j:j + k] for c in cols) if k < size else cols, self.n_events,
                                          last_t, W, H, path, src.max_gap_us, shift, out=part)
                            last_t = self._accept(part, last_t, shift)
                            fill += k
                            j += k
                            if fill == n:
                                out, cur = cur, None
                                yield out
                                del out, part
                        continue
                    if shift:
                        raw = clone_events(raw)
                        raw["t"] -= shift
                    _check_chunk(raw, self.n_events, last_t, W, H, path, src.max_gap_us)
                    last_t = self._accept(raw, last_t, shift)
                    if cur is not None:    # after columns: into the output chunk being filled
                        k = min(n - fill, raw.size)
                        copy_events(cur[fill:fill + k], raw[:k])
                        fill += k
                        raw = raw[k:]
                        if fill == n:
                            out, cur = cur, None
                            yield out
                            del out
                        if not raw.size:
                            continue
                    pending.append(raw)
                    n_pending += raw.size
                    while n_pending >= n:
                        buf = pending[0] if len(pending) == 1 else concat_events(pending)
                        yield buf[:n]
                        rest = buf[n:]
                        pending = [rest] if rest.size else []
                        n_pending = rest.size
                        del buf, rest
                    del raw
            if cur is not None and fill:
                yield cur[:fill]
            if n_pending:
                yield pending[0] if len(pending) == 1 else concat_events(pending)
            self.t_last = last_t
            _check_count(path, src.n_events_stored, self.n_events)
            if self.n_events == 0 and not self.allow_empty:
                raise UserError(f"{path}: recording holds no events")
            if self.duration_us is not None and last_t is not None and self.duration_us <= last_t:
                raise UserError(f"{path}: stored duration {self.duration_us} us ends before the last event "
                                f"at {last_t} us")
            if self.duration_us is None:
                self.duration_us = last_t + 1 if last_t is not None else 0
            ok = True
        except GeneratorExit:   # the caller stopped reading: it decides (close, or __exit__ with its error)
            raise
        except BaseException:
            self._fail()
            raise
        finally:
            src.close()
        if ok:
            self._give_note()

    def _accept(self, ev: np.ndarray, last_t, shift: int) -> int:
        """Count a validated piece of the stream (span checked); return its last timestamp."""
        t = ev["t"]
        if int(t[-1]) >= MAX_SPAN_US:   # sorted: t[-1] is the latest
            j = int(np.searchsorted(t, MAX_SPAN_US))
            raise _span_error(self.path, self.n_events + j, int(t[j]) + shift)
        if last_t is None:
            self.t_first = int(t[0])
        self.n_events += ev.size
        return int(t[-1])


_CHUNK_OK = []   # [kernel or None], compiled on first use (numba's import and compile cost ~1 s)
_PACK_OK = []


def _pack_kernel():
    """A numba kernel that writes four integer columns into an EVENT_DTYPE array and validates
    them in the same pass (t - shift >= 0 and non-decreasing, x < W, y < H, p in {-1, 0, 1} with
    -1 stored as 0, gaps below max_gap); False on the first problem (the caller then says what)."""
    if not _PACK_OK:
        try:
            import numba as nb

            @nb.njit(cache=True, nogil=True)
            def pack(t, x, y, p, out, shift, last_t, W, H, max_gap):  # pragma: no cover - compiled
                prev = last_t
                for i in range(t.shape[0]):
                    ti = np.int64(t[i]) - shift
                    xi = np.int64(x[i])
                    yi = np.int64(y[i])
                    pi = np.int64(p[i])
                    if ti < 0 or ti < prev or xi < 0 or xi >= W or yi < 0 or yi >= H or pi < -1 or pi > 1:
                        return False
                    if max_gap > 0 and (i > 0 or last_t >= 0) and ti - prev >= max_gap:
                        return False
                    e = out[i]
                    e.t = ti
                    e.x = xi
                    e.y = yi
                    e.p = 1 if pi == 1 else 0
                    prev = ti
                return True

            _PACK_OK.append(pack)
        except ImportError:  # pragma: no cover
            _PACK_OK.append(None)
    return _PACK_OK[0]


def _pack_checked(cols, offset: int, last_t, W: int, H: int, path, max_gap, shift: int,
                  out: Optional[np.ndarray] = None) -> np.ndarray:
    """EVENT_DTYPE array of integer columns ``(t, x, y, p)``, validated (written into ``out`` when
    given, an EVENT_DTYPE array of their length); any problem is reported by :func:`to_events` /
    :func:`_check_chunk` with their messages."""
    t, x, y, p = cols
    kernel = _pack_kernel()
    # (uint64 timestamps of 2**63 or more wrap negative in the kernel and are refused, as to_events does)
    if (kernel is not None and all(getattr(a, "dtype", None) is not None and a.dtype.kind in "biu" and a.ndim == 1
                                   for a in cols) and len({a.shape[0] for a in cols}) == 1):
        dst = np.empty(t.shape[0], EVENT_DTYPE) if out is None else out
        if kernel(t, x, y, p, dst, int(shift), -1 if last_t is None else int(last_t), int(W), int(H),
                  int(max_gap or 0)):
            return dst
    if all(getattr(a, "ndim", None) == 1 and a.dtype.kind in "biu" and a.size for a in (x, y)):
        _check_coordinates(path, offset, x, y)     # (names the event; to_events cannot know its number)
    ev = to_events(t, x, y, p, source=str(path))
    if shift:
        ev["t"] -= shift
    _check_chunk(ev, offset, last_t, W, H, path, max_gap)
    if out is None:
        return ev
    copy_events(out, ev)
    return out


def _chunk_kernel():
    """A numba kernel that validates a chunk in one pass (instead of six numpy passes); when it
    finds a problem, the numpy code in :func:`_check_chunk` says what and where."""
    if not _CHUNK_OK:
        try:
            import numba as nb

            @nb.njit(cache=True, nogil=True)
            def ok(t, x, y, p, last_t, W, H, max_gap):  # pragma: no cover - compiled
                prev = last_t
                for i in range(t.shape[0]):
                    ti = t[i]
                    if ti < 0 or ti < prev or x[i] >= W or y[i] >= H or p[i] < 0 or p[i] > 1:
                        return False
                    if max_gap > 0 and (i > 0 or last_t >= 0) and ti - prev >= max_gap:
                        return False
                    prev = ti
                return True

            _CHUNK_OK.append(ok)
        except ImportError:  # pragma: no cover
            _CHUNK_OK.append(None)
    return _CHUNK_OK[0]


def _check_chunk(ev: np.ndarray, offset: int, last_t, W: int, H: int, path, max_gap) -> None:
    """Validate one chunk of a stream (global event indices in messages)."""
    kernel = _chunk_kernel() if ev.size >= 65536 else None
    if kernel is not None and kernel(ev["t"], ev["x"], ev["y"], ev["p"], -1 if last_t is None else int(last_t),
                                     int(W), int(H), int(max_gap or 0)):
        return
    t = ev["t"]
    tmin = int(t.min())
    if tmin < 0:
        i = offset + int(np.argmax(t < 0))
        raise UserError(f"{path}: negative timestamp {tmin} us (event {i})")
    if last_t is not None and int(t[0]) < last_t:
        raise UserError(f"{path}: timestamps decrease at event {offset} ({last_t} -> {int(t[0])} us); "
                        f"neuromap needs time-sorted recordings")
    d = np.diff(t)
    if d.size and int(d.min()) < 0:
        i = int(np.argmax(d < 0)) + 1
        raise UserError(f"{path}: timestamps decrease at event {offset + i} ({int(t[i - 1])} -> {int(t[i])} us); "
                        f"neuromap needs time-sorted recordings")
    if max_gap is not None:
        gaps = d if last_t is None else np.concatenate([[int(t[0]) - last_t], d])
        if gaps.size and int(gaps.max()) >= max_gap:
            j = int(np.argmax(gaps >= max_gap))
            i = offset + j + (0 if last_t is not None else 1)
            raise UserError(f"{path}: timestamps jump by {int(gaps[j])} us at event {i}: the file is not "
                            f"time-sorted (its 32-bit timestamps wrap, so a decrease reads as a jump)")
    if int(ev["x"].max()) >= W or int(ev["y"].max()) >= H:
        j = int(np.argmax((ev["x"] >= W) | (ev["y"] >= H)))
        raise UserError(f"{path}: event {offset + j} at (x={int(ev['x'][j])}, y={int(ev['y'][j])}) is outside "
                        f"the {W}x{H} sensor")
    p = ev["p"]
    if int(p.min()) < 0 or int(p.max()) > 1:
        j = int(np.argmax((p < 0) | (p > 1)))
        raise UserError(f"{path}: event {offset + j} has polarity {int(p[j])} (expected 0 or 1)")


def _check_count(path, stored, found) -> None:
    if stored is not None and stored != found:
        raise UserError(f"{path}: holds {found} events but its header says {stored}: the file is "
                        f"{'truncated' if found < stored else 'damaged'}")


def open_stream(path: str | os.PathLike, chunk_events: int = DEFAULT_CHUNK_EVENTS, *,
                allow_empty: bool = False, sensor=None, t0: Optional[str] = None) -> EventStream:
    """Open ``path`` for chunked reading; see :class:`EventStream`."""
    return EventStream(path, chunk_events, allow_empty=allow_empty, sensor=sensor, t0=t0)


def iter_chunks(path: str | os.PathLike, chunk_events: int = DEFAULT_CHUNK_EVENTS, *,
                allow_empty: bool = False, sensor=None, t0: Optional[str] = None) -> Iterator[np.ndarray]:
    """Validated, time-sorted EVENT_DTYPE chunks of ``path``: each exactly ``chunk_events`` long
    except the last. Memory stays bounded by a few chunks whatever the file size. Raises
    :class:`UserError` (when the file is opened, or while iterating) on any problem."""
    return iter(EventStream(path, chunk_events, allow_empty=allow_empty, sensor=sensor, t0=t0))


def read_recording(path: str | os.PathLike, *, allow_empty: bool = False, sensor=None,
                   t0: Optional[str] = None) -> Recording:
    """Read a recording by extension; validate it; raise UserError on any problem (also when the
    whole recording would not fit the memory budget, :mod:`neuromap.memory`)."""
    from neuromap import memory

    stream = EventStream(path, DEFAULT_CHUNK_EVENTS, allow_empty=allow_empty, sensor=sensor, t0=t0)
    parts, n = [], 0
    for part in stream:
        n += part.size
        memory.check(2 * n * EVENT_DTYPE.itemsize, f"{path}: reading the whole recording ({n:,} events so far)")
        parts.append(part)
    if len(parts) == 1 and parts[0].base is not None:
        parts[0] = clone_events(parts[0])      # a view (of a decoder's shared memory, say): a recording owns its events
    events = concat_events(parts) if len(parts) > 1 else (parts[0] if parts else np.empty(0, EVENT_DTYPE))
    del parts
    meta = dict(stream.meta)
    meta["sensor_from_file"] = stream.sensor_source == "file"
    rec = Recording(events, stream.sensor_size, stream.duration_us, meta=meta)
    return rec.validate(allow_empty=allow_empty)


def probe(path: str | os.PathLike, *, check: bool = False, sensor=None, t0: Optional[str] = None) -> dict:
    """What a recording holds, without loading it: a dict with ``path``, ``format``,
    ``encoding`` (layout / EVT version where it applies), ``sensor_size`` (W, H),
    ``sensor_from_file``, ``sensor_source`` ("file", "--sensor" or "events") and ``sensor_note``
    (how the file gives it, where that is not plain), ``n_events``, ``t_first``, ``t_last`` (us),
    ``duration_us`` (from t = 0), ``duration_s``, ``rate_hz`` (events per second of duration),
    ``span_s`` and ``span_rate_hz`` (from the first to the last event), ``file_bytes`` and
    ``streamed``.

    Formats whose header or layout gives the count (npz, HDF5) are answered from that and from the
    first and last events; the others are decoded chunk by chunk (bounded memory), and then every
    event is validated too (``streamed`` True). ``check=True`` streams and validates every format.
    Raises UserError on a malformed file or one with no events."""
    path = Path(path)
    stream = EventStream(path, DEFAULT_CHUNK_EVENTS, sensor=sensor, t0=t0)
    src = stream._src
    info = None
    if src.quick is not None and not check:
        try:
            with reworded(path, stream.format):
                info = src.quick()
        except BaseException:
            src.close()
            raise
        if info is not None:
            src.close()
    if info is not None:
        n, t0_, t1 = int(info["n_events"]), info.get("t_first"), info.get("t_last")
        _check_count(path, src.n_events_stored, n)
        if n == 0:
            raise UserError(f"{path}: recording holds no events")
        shift = 0
        duration = stream.duration_us
        if t0_ is not None and int(t0_) > 0 and (stream.t0 == "first" or (duration is None and t0_ >= EPOCH_SHIFT_US)):
            shift = int(t0_)
            stream.meta["t_origin_us"] = shift
            if duration is not None:
                duration -= shift
        t0_, t1 = int(t0_) - shift, int(t1) - shift
        if t0_ < 0:
            raise UserError(f"{path}: negative timestamp {t0_} us (event 0)")
        if t1 < t0_:
            raise UserError(f"{path}: timestamps decrease (first {t0_} us, last {t1} us); neuromap needs "
                            f"time-sorted recordings")
        if t1 >= MAX_SPAN_US:
            raise _span_error(path, n - 1, t1 + shift)
        W, H = stream.sensor_size
        for i, xy in ((0, info.get("xy_first")), (n - 1, info.get("xy_last"))):
            if xy is not None and (int(xy[0]) >= W or int(xy[1]) >= H):   # as --check would say
                raise UserError(f"{path}: event {i} at (x={int(xy[0])}, y={int(xy[1])}) is outside the {W}x{H} sensor")
        duration = duration if duration is not None else t1 + 1
        if duration <= t1:
            raise UserError(f"{path}: stored duration {duration} us ends before the last event at {t1} us")
        streamed = False
        stream._give_note()   # (the streamed branch gives it at the end of the stream)
    else:
        for _ in stream:
            pass
        n, t0_, t1, duration = stream.n_events, stream.t_first, stream.t_last, stream.duration_us
        streamed = True
    span = int(t1) - int(t0_)
    out = {
        "path": str(path),
        "format": stream.format,
        "encoding": stream.meta.get("encoding", stream.format),
        "sensor_size": tuple(stream.sensor_size),
        "sensor_from_file": stream.sensor_source == "file",
        "sensor_source": stream.sensor_source,
        "n_events": int(n),
        "t_first": int(t0_),
        "t_last": int(t1),
        "duration_us": int(duration),
        "duration_s": int(duration) / 1e6,
        "rate_hz": (int(n) / (int(duration) / 1e6)) if duration else 0.0,
        "span_s": span / 1e6,
        "span_rate_hz": (int(n) / (span / 1e6)) if span > 0 else 0.0,
        "file_bytes": path.stat().st_size,
        "streamed": streamed,
    }
    if stream.meta.get("sensor_note"):
        out["sensor_note"] = stream.meta["sensor_note"]
    if "t_origin_us" in stream.meta:
        out["t_origin_us"] = int(stream.meta["t_origin_us"])
    return out


# ------------------------------------------------------------------------------------ writing
def write_recording(rec: Recording, path: str | os.PathLike) -> Path:
    """Write ``rec`` atomically in the format named by ``path``'s extension."""
    path = Path(path)
    fmt = format_for(path)
    if fmt.write is None:
        raise UserError(f"{path}: format {fmt.name} is read-only in neuromap")
    rec.validate(allow_empty=True)
    with atomic_path(path) as tmp:
        fmt.write(rec, tmp)
    return path


def write_chunks(path: str | os.PathLike, chunks: Iterable[np.ndarray], sensor_size: tuple[int, int],
                 duration_us: Optional[int] = None) -> Path:
    """Write a time-sorted stream of EVENT_DTYPE chunks atomically. Formats with a streaming
    writer (hdf5, csv, aedat4) keep memory bounded; the others collect the chunks first."""
    path = Path(path)
    fmt = format_for(path)
    sensor_size = _check_sensor(sensor_size, str(path))
    if fmt.write_stream is None:
        if fmt.write is None:
            raise UserError(f"{path}: format {fmt.name} is read-only in neuromap")
        parts = list(chunks)
        ev = np.concatenate(parts) if parts else np.empty(0, EVENT_DTYPE)
        return write_recording(Recording(ev, sensor_size, duration_us), path)
    checked = _checked_chunks(chunks, sensor_size, str(path))
    with atomic_path(path) as tmp:
        fmt.write_stream(tmp, checked, sensor_size, duration_us)
    return path


def _checked_chunks(chunks, sensor_size, source):
    W, H = sensor_size
    last_t, n = None, 0
    for ch in chunks:
        if not isinstance(ch, np.ndarray) or ch.dtype != EVENT_DTYPE:
            raise UserError(f"{source}: chunks must be EVENT_DTYPE arrays")
        if not ch.size:
            continue
        _check_chunk(ch, n, last_t, W, H, source, None)
        last_t = int(ch["t"][-1])
        n += ch.size
        yield ch


# ------------------------------------------------------------------------------------ helpers
def to_events(t, x, y, p, *, source: str) -> np.ndarray:
    """:func:`neuromap.events.make_events` for integer columns, with min/max checks instead of
    ``np.isin`` (5x faster on 1 M events); anything unusual (floats, other shapes, values out of
    range) goes through ``make_events`` itself, for its checks and messages."""
    cols = [np.asarray(a) for a in (t, x, y, p)]
    if cols[0].dtype.kind == "f" and cols[0].ndim == 1:
        _check_float_t(cols[0], source)
    if (any(a.ndim != 1 or a.dtype.kind not in "biu" for a in cols)
            or len({a.shape[0] for a in cols}) != 1):
        return make_events(t, x, y, p, source=source)
    n = cols[0].shape[0]
    out = np.empty(n, dtype=EVENT_DTYPE)
    if not n:
        return out
    for a in cols[1:3]:
        if a.dtype != np.uint16 and (int(a.min()) < 0 or int(a.max()) > 65535):
            return make_events(t, x, y, p, source=source)
    pmin, pmax = int(cols[3].min()), int(cols[3].max())
    if pmin < -1 or pmax > 1:
        return make_events(t, x, y, p, source=source)
    out["t"] = cols[0]
    out["x"] = cols[1]
    out["y"] = cols[2]
    out["p"] = cols[3] if pmin >= 0 else (cols[3] > 0)
    return out


def _check_float_t(t: np.ndarray, source: str) -> None:
    """Refuse float timestamps that are not whole microseconds, saying when they look like seconds."""
    whole = np.isfinite(t) & (t == np.round(t))
    if whole.all():
        return
    secs = np.isfinite(t).all() and np.abs(t).max() < 1e5
    hint = ": these look like seconds (all below 1e5, with fractions); store round(t * 1e6) as integers"
    raise UserError(f"{source}: field 't' must hold integers, microseconds; got {t.dtype} values such as "
                    f"{float(t[np.argmin(whole)])!r}{hint if secs else ''}")


_loaded = False


def _load_builtin() -> None:
    global _loaded
    if _loaded:
        return
    now = code_fingerprint()
    if CODE_FINGERPRINT and now and now != CODE_FINGERPRINT:
        raise CodeChangedError(
            f"neuromap's recording readers ({Path(__file__).resolve().parent}) changed on disk while this "
            f"process was running; it would mix old and new code: run the command again")
    _loaded = True
    import importlib

    for name in ("npz", "csv", "hdf5", "aedat4", "prophesee"):
        importlib.import_module(f"neuromap.events.io.{name}")
