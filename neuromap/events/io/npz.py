"""``.npz`` recordings: 1-D arrays ``t`` (int64 us), ``x``, ``y`` (uint16), ``p`` (int8 or
bool, 0/1 or -1/+1), optional ``sensor_size`` = [width, height] and ``duration_us``.

Chunked reading streams the four ``.npy`` members of the zip side by side (the npy header is read
with :mod:`numpy.lib.format`, then ``chunk`` elements at a time), so a compressed or stored npz of
any size is read in bounded memory; :func:`numpy.load` is not used for the event arrays because
it inflates a whole member at once. Without ``sensor_size`` the sensor is taken from the events
(:class:`neuromap.events.io.EventStream`). Before anything is inflated, each member's npy header
must agree with the size the zip directory gives it, and no member may claim to inflate more than
:data:`MAX_RATIO`:1 (a zip bomb). Stored (uncompressed, ``np.savez``) members are memory-mapped
and read without copying through zipfile (their CRC is then not checked: the events are validated
as always); compressed members are inflated ``chunk`` elements at a time, CRC checked, the four
side by side in threads and one chunk ahead.
"""
from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from neuromap import machine
from neuromap.errors import UserError
from neuromap.events import CELEX5_SENSOR, Recording
from neuromap.events.io import Format, Source, register, to_events

FIELDS = ("t", "x", "y", "p")
_MAX_HEADER = 1 << 16
#: deflate cannot compress more than 1032:1; a member claiming more is a zip bomb (nested or
#: overlapping data, or another codec pushed to an extreme) and is refused before it is inflated.
MAX_RATIO = 1100
#: Compressed recordings of at least this many bytes (inflated) are inflated member by member in
#: threads (measured on 20 M events: see benchmarks/README.md).
PARALLEL_BYTES = 4 << 20


def sniff(head: bytes) -> bool:
    return head[:4] in (b"PK\x03\x04", b"PK\x05\x06")


class _Member:
    """One ``.npy`` member of an open zip, read sequentially."""

    def __init__(self, zf: zipfile.ZipFile, name: str, path: Path):
        self.name = name
        info = zf.getinfo(name + ".npy")
        _check_ratio(info, path)
        self.f = zf.open(info)
        try:
            version = np.lib.format.read_magic(self.f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(self.f, max_header_size=_MAX_HEADER)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(self.f, max_header_size=_MAX_HEADER)
            else:
                raise UserError(f"{path}: member {name}.npy has unsupported npy version {version}")
        except UserError:
            self.f.close()
            raise
        except Exception as exc:
            self.f.close()
            raise UserError(f"{path}: member {name}.npy has no valid npy header ({type(exc).__name__})") from None
        if dtype.hasobject or dtype.kind not in "biuf" or dtype.fields is not None:
            self.f.close()
            raise UserError(f"{path}: array {name!r} must hold numbers, got dtype {dtype}")
        self.shape, self.dtype = shape, dtype
        self.path = path
        self.stored = info.compress_type == zipfile.ZIP_STORED and not fortran
        self.info = info
        self.data_offset = None   # absolute file offset of the data of a stored member (for mmap)
        # the npy header's shape must match what the zip directory says the member holds
        claimed = int(np.prod(shape, dtype=object)) * dtype.itemsize
        held = info.file_size - self.f.tell()
        if claimed != held:
            self.f.close()
            raise UserError(f"{path}: array {name!r} claims shape {tuple(shape)} ({claimed:,} bytes) but its member "
                            f"holds {held:,} bytes: the file is damaged")

    def map_at(self, fileobj, header_len: int) -> None:
        """Locate a stored member's data in the file, for :meth:`view` (memory-mapped reading)."""
        fileobj.seek(self.info.header_offset)
        local = fileobj.read(30)
        if len(local) != 30 or local[:4] != b"PK\x03\x04":
            raise UserError(f"{self.path}: member {self.name}.npy has a damaged local header")
        n_name, n_extra = int.from_bytes(local[26:28], "little"), int.from_bytes(local[28:30], "little")
        self.data_offset = self.info.header_offset + 30 + n_name + n_extra + header_len
        self.pos = 0

    def view(self, mm, n: int) -> np.ndarray:
        """The next ``n`` elements of a stored member, out of the file's memory map ``mm`` (no
        copy; valid while used)."""
        size = self.dtype.itemsize
        start = self.data_offset + self.pos * size
        self.pos += n
        return np.frombuffer(mm, dtype=self.dtype, count=n, offset=start)

    def read(self, n: int) -> np.ndarray:
        want = n * self.dtype.itemsize
        data = self.f.read(want)
        if len(data) != want:
            raise UserError(f"{self.path}: array {self.name!r} is truncated (file cut short)")
        return np.frombuffer(data, dtype=self.dtype)

    def finish(self) -> None:
        """Read to the end, so that zipfile checks the member's CRC; refuse trailing bytes."""
        if self.f.read(1):
            raise UserError(f"{self.path}: array {self.name!r} has trailing bytes after its data")
        self.f.close()

    def close(self) -> None:
        try:
            self.f.close()
        except Exception:
            pass


def _map(fileobj, members, path: Path):
    """The whole file, memory-mapped read-only once (the members' data are views of it; the map is
    released when the last view is), read ahead sequentially."""
    import mmap

    size = os.fstat(fileobj.fileno()).st_size
    end = max(m.data_offset + int(m.shape[0]) * m.dtype.itemsize for m in members)
    if end > size:
        raise UserError(f"{path}: the npz file is truncated (its arrays run to byte {end:,}, it holds {size:,})")
    mm = mmap.mmap(fileobj.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        mm.madvise(mmap.MADV_SEQUENTIAL)
    except (AttributeError, OSError):  # pragma: no cover
        pass
    return mm


class _Ahead:
    """The pages of a mapped recording's next chunk, faulted in by a thread while the reader's
    consumer packs this one (``MADV_POPULATE_READ`` through :func:`neuromap.machine.advise`, which
    releases the interpreter lock): the disk read of chunk k+1 overlaps the work on chunk k, and
    the consumer's page faults find the pages mapped. Why: with the kernel's read-ahead alone the
    consumer waited on the disk for every chunk. The benchmark's 20 M-event stored npz (260 MB),
    cold, 11 rounds side by side, 2026-12-25: 171.7 M events/s against 158.1 without the thread
    (1.07x paired), the same warm (491 / 474)."""

    def __init__(self, mm, members, n: int, total: int):
        from concurrent.futures import ThreadPoolExecutor

        self._pin = np.frombuffer(mm, dtype=np.uint8)     # (only for the map's address)
        self.addr = self._pin.ctypes.data
        self.columns = [(m.data_offset, m.dtype.itemsize) for m in members]
        self.n, self.total = n, total
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="neuromap-npz")
        self.next = self.pool.submit(self._load, 0)

    def _load(self, done: int) -> None:
        k = min(self.n, self.total - done)
        for offset, size in self.columns:
            a = self.addr + offset + done * size
            if not machine.advise(a, k * size, machine.MADV_POPULATE_READ):
                machine.advise(a, k * size, machine.MADV_WILLNEED)   # (older kernels: read ahead only)

    def wait(self, done: int, k: int) -> None:
        """Chunk ``[done, done + k)`` is mapped; the one after it is being mapped."""
        self.next.result()
        if done + k < self.total:
            self.next = self.pool.submit(self._load, done + k)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        self._pin = None


def _check_ratio(info: zipfile.ZipInfo, path: Path) -> None:
    if info.file_size > MAX_RATIO * max(info.compress_size, 1) and info.file_size > (1 << 20):
        raise UserError(f"{path}: member {info.filename} inflates {info.compress_size:,} bytes to "
                        f"{info.file_size:,} (more than {MAX_RATIO}:1, beyond what deflate can do): a zip bomb, "
                        f"refused")


def _small(zf: zipfile.ZipFile, name: str, path: Path):
    m = _Member(zf, name, path)
    try:
        if m.dtype.kind not in "biuf" or int(np.prod(m.shape, dtype=object)) > 16:
            raise UserError(f"{path}: {name} must be a small numeric array")
        return m.read(int(np.prod(m.shape, dtype=object))).reshape(m.shape)
    finally:
        m.close()


def _whole(a: np.ndarray, name: str, what: str, path: Path) -> None:
    """Refuse floats that are not whole numbers (``int()`` would cut 640.5 to 640 without a word)."""
    if a.dtype.kind == "f" and not (np.isfinite(a) & (a == np.round(a))).all():
        raise UserError(f"{path}: {name} must be {what}, got {a.tolist()}")


def _describe(zf: zipfile.ZipFile, path: Path):
    names = {n[:-4] for n in zf.namelist() if n.endswith(".npy")}
    missing = [k for k in FIELDS if k not in names]
    if missing:
        raise UserError(f"{path}: npz recording lacks array(s) {', '.join(missing)}")
    sensor, from_file = CELEX5_SENSOR, False
    if "sensor_size" in names:
        s = _small(zf, "sensor_size", path).ravel()
        if s.size != 2:
            raise UserError(f"{path}: sensor_size must hold [width, height]")
        _whole(s, "sensor_size", "[width, height] in whole pixels", path)
        sensor, from_file = (int(s[0]), int(s[1])), True
    duration = None
    if "duration_us" in names:
        d = _small(zf, "duration_us", path).ravel()
        if d.size != 1:
            raise UserError(f"{path}: duration_us must be one number")
        _whole(d, "duration_us", "whole microseconds", path)
        duration = int(d[0])
        if duration < 0:
            raise UserError(f"{path}: duration_us is negative")
    return sensor, from_file, duration


def _open_members(zf, path):
    members = []
    try:
        for k in FIELDS:
            members.append(_Member(zf, k, path))
    except BaseException:
        for m in members:
            m.close()
        raise
    shapes = {m.name: m.shape for m in members}
    if any(len(s) != 1 for s in shapes.values()):
        bad = next(k for k, s in shapes.items() if len(s) != 1)
        for m in members:
            m.close()
        raise UserError(f"{path}: field {bad!r} must be 1-D, got shape {shapes[bad]}")
    if len({s[0] for s in shapes.values()}) != 1:
        for m in members:
            m.close()
        raise UserError(f"{path}: fields t, x, y, p have different lengths "
                        f"{sorted({s[0] for s in shapes.values()})}")
    return members


def open_npz(path: Path) -> Source:
    with zipfile.ZipFile(path) as zf:
        sensor, from_file, duration = _describe(zf, path)

    def chunks(n: int):
        with zipfile.ZipFile(path) as zf:
            members = _open_members(zf, path)
            raw = pool = ahead = pages = None
            try:
                total = members[0].shape[0]
                mapped = all(m.stored for m in members) and total > 0
                mm = None
                if mapped:   # stored (uncompressed) members: memory-mapped, not copied through zipfile
                    raw = open(path, "rb")
                    for m in members:
                        m.map_at(raw, m.f.tell())
                    mm = _map(raw, members, path)
                    pages = _Ahead(mm, members, n, total)
                elif total * sum(m.dtype.itemsize for m in members) >= PARALLEL_BYTES:
                    # compressed members: inflated side by side in threads (zlib releases the GIL),
                    # the next chunk while the registry packs this one
                    from concurrent.futures import ThreadPoolExecutor

                    pool = ThreadPoolExecutor(len(members), thread_name_prefix="neuromap-npz")
                done = 0
                while done < total:
                    k = min(n, total - done)
                    if mapped:
                        pages.wait(done, k)
                        cols = tuple(m.view(mm, k) for m in members)
                    elif pool is None:
                        cols = tuple(m.read(k) for m in members)
                    else:
                        futures = ahead or [pool.submit(m.read, k) for m in members]
                        cols = tuple(f.result() for f in futures)
                        k_next = min(n, total - done - k)
                        ahead = [pool.submit(m.read, k_next) for m in members] if k_next > 0 else None
                    yield cols      # integer columns are packed and checked by the registry in one pass
                    del cols
                    done += k
                if not mapped:
                    for m in members:
                        m.finish()
            finally:
                if pool is not None:
                    pool.shutdown(wait=True, cancel_futures=True)
                if pages is not None:
                    pages.close()
                for m in members:
                    m.close()
                if raw is not None:
                    raw.close()

    def quick():
        with zipfile.ZipFile(path) as zf:
            members = _open_members(zf, path)
            try:
                t = members[0]
                total = t.shape[0]
                if total == 0:
                    return {"n_events": 0, "t_first": None, "t_last": None}
                first = to_events(*[m.read(1) for m in members], source=str(path))
                last = first
                if total > 1:
                    for m in members:   # forward seek: zipfile inflates and discards, memory stays bounded
                        m.f.seek((total - 2) * m.dtype.itemsize, 1)
                    last = to_events(*[m.read(1) for m in members], source=str(path))
                # (the registry checks the first and last events' x, y against the sensor)
                return {"n_events": total, "t_first": int(first["t"][0]), "t_last": int(last["t"][0]),
                        "xy_first": (int(first["x"][0]), int(first["y"][0])),
                        "xy_last": (int(last["x"][0]), int(last["y"][0]))}
            finally:
                for m in members:
                    m.close()

    return Source("npz", path, sensor, chunks, sensor_from_file=from_file, duration_us=duration,
                  meta={"source": str(path)}, quick=quick)


def write(rec: Recording, path: Path) -> None:
    with open(path, "wb") as f:
        np.savez_compressed(f, t=rec.events["t"], x=rec.events["x"], y=rec.events["y"], p=rec.events["p"],
                            sensor_size=np.array(rec.sensor_size, dtype=np.int64),
                            duration_us=np.int64(rec.duration_us))


register(Format("npz", (".npz",), open_npz, write, sniff=sniff, description="numpy .npz (zip) archive"))
