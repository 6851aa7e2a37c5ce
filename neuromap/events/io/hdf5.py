"""HDF5 recordings (``.h5``, ``.hdf5``, ``.hdf``), read and written with h5py.

Two layouts are read:

* **plain**: a group ``events`` with 1-D datasets ``t`` (us), ``x``, ``y``, ``p`` of equal length
  (a compound dataset ``events`` with those fields is accepted too);
* **metavision**: the Prophesee/Metavision event file, a compound dataset ``CD/events`` with fields
  ``x, y, p, t`` (and ``CD/indexes``, ignored). Metavision's own files compress ``CD/events`` with
  their ECF codec: reading those needs Prophesee's ``hdf5_ecf`` plugin on ``HDF5_PLUGIN_PATH``;
  without it neuromap says so.

The sensor size comes from, in this order: a ``sensor_size`` = [W, H] attribute (on the events
group/dataset or the root), ``width``/``height`` attributes, or the root ``geometry`` attribute
("WxH", as Metavision writes it). ``duration_us`` (attribute) is kept when present.

:func:`write` writes the plain layout (chunked, uncompressed, resizable; ``sensor_size`` and
``duration_us`` attributes, plus ``geometry`` on the root); ``write(rec, path, layout="metavision")``
writes an uncompressed ``CD/events`` table. Reading is by slices of ``chunk_events`` rows, in
the sandboxed decoder process (:mod:`neuromap.events.io._sandbox`): fuzzing found a one-byte change that
makes HDF5 2.0.0 (bundled with h5py 3.16) loop forever reading the root attributes
(tests/test_io.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from neuromap.errors import UserError
from neuromap.events import CELEX5_SENSOR, EVENT_DTYPE, Recording
from neuromap.events.io import Format, Source, register, to_events

FIELDS = ("t", "x", "y", "p")
SIGNATURE = b"\x89HDF\r\n\x1a\n"
ECF_FILTER = 0x8ECF
#: Metavision's CD event record.
METAVISION_DTYPE = np.dtype({"names": ["x", "y", "p", "t"], "formats": ["<u2", "<u2", "<i2", "<i8"],
                             "offsets": [0, 2, 4, 8], "itemsize": 16})
WRITE_CHUNK = 1 << 18


def sniff(head: bytes) -> bool:
    # the superblock is at 0 or after a user block of 512, 1024, 2048 ... bytes
    if head[:8] == SIGNATURE:
        return True
    off = 512
    while off + 8 <= len(head):
        if head[off:off + 8] == SIGNATURE:
            return True
        off *= 2
    return False


def _h5py():
    import h5py

    return h5py


def _attr_text(v) -> str:
    if isinstance(v, bytes):
        return v.decode("ascii", "replace")
    if isinstance(v, np.ndarray) and v.size == 1:
        return _attr_text(v.ravel()[0])
    return str(v)


def _sensor_from_attrs(objs, path) -> tuple[tuple[int, int] | None, int | None]:
    sensor, duration = None, None
    for obj in objs:
        a = obj.attrs
        if sensor is None and "sensor_size" in a:
            s = np.asarray(a["sensor_size"]).ravel()
            if s.size != 2 or s.dtype.kind not in "iuf":
                raise UserError(f"{path}: attribute sensor_size must be [width, height]")
            sensor = (int(s[0]), int(s[1]))
        if sensor is None and "width" in a and "height" in a:
            try:
                sensor = (int(np.asarray(a["width"]).ravel()[0]), int(np.asarray(a["height"]).ravel()[0]))
            except (ValueError, TypeError, IndexError):
                raise UserError(f"{path}: attributes width/height are not numbers") from None
        if sensor is None and "geometry" in a:
            text = _attr_text(a["geometry"]).strip().lower()
            try:
                w, h = text.split("x")
                sensor = (int(w), int(h))
            except ValueError:
                raise UserError(f"{path}: attribute geometry must be 'WIDTHxHEIGHT', got {text[:40]!r}") from None
        if duration is None and "duration_us" in a:
            d = np.asarray(a["duration_us"]).ravel()
            if d.size != 1 or d.dtype.kind not in "iu":
                raise UserError(f"{path}: attribute duration_us must be one integer")
            duration = int(d[0])
            if duration < 0:
                raise UserError(f"{path}: attribute duration_us is negative")
    return sensor, duration


class _Layout:
    """Where the events are in an open file: ``columns`` (name -> dataset) or one ``table``."""

    def __init__(self, f, path: Path):
        h5py = _h5py()
        self.table = None
        self.columns = None
        cd = f.get("CD")
        ev = f.get("events")
        if isinstance(cd, h5py.Group) and isinstance(cd.get("events"), h5py.Dataset):
            self.kind, self.table, self.holder = "metavision", cd["events"], cd
        elif isinstance(ev, h5py.Group):
            missing = [k for k in FIELDS if not isinstance(ev.get(k), h5py.Dataset)]
            if missing:
                raise UserError(f"{path}: HDF5 group 'events' lacks dataset(s) {', '.join(missing)}")
            self.kind, self.columns, self.holder = "plain", {k: ev[k] for k in FIELDS}, ev
        elif isinstance(ev, h5py.Dataset):
            self.kind, self.table, self.holder = "plain-table", ev, ev
        else:
            raise UserError(f"{path}: no events in this HDF5 file (expected a group events/{{t,x,y,p}} "
                            f"or Metavision's CD/events table)")
        if self.table is not None:
            names = self.table.dtype.names or ()
            missing = [k for k in FIELDS if k not in names]
            if missing:
                raise UserError(f"{path}: HDF5 table {self.table.name} lacks field(s) {', '.join(missing)}")
            if self.table.ndim != 1:
                raise UserError(f"{path}: HDF5 table {self.table.name} must be 1-D, got shape {self.table.shape}")
            for k in FIELDS:
                kind = self.table.dtype[k].kind
                if kind not in "biuf":
                    raise UserError(f"{path}: field {k!r} of {self.table.name} must hold numbers, got {self.table.dtype[k]}")
            self.n = int(self.table.shape[0])
        else:
            shapes = {k: d.shape for k, d in self.columns.items()}
            for k, d in self.columns.items():
                if d.ndim != 1:
                    raise UserError(f"{path}: dataset events/{k} must be 1-D, got shape {d.shape}")
                if d.dtype.kind not in "biuf":
                    raise UserError(f"{path}: dataset events/{k} must hold numbers, got dtype {d.dtype}")
            if len({s[0] for s in shapes.values()}) != 1:
                raise UserError(f"{path}: datasets events/t, x, y, p have different lengths "
                                f"{sorted({s[0] for s in shapes.values()})}")
            self.n = int(shapes["t"][0])
        self.path = path
        for ds in self.datasets():
            _check_stored(ds, self.n, path)

    def datasets(self):
        return [self.table] if self.table is not None else list(self.columns.values())

    def raw_columns(self, i0: int, i1: int) -> tuple:
        """Rows ``i0:i1`` as the file stores them: ``(t, x, y, p)`` arrays (no conversion)."""
        try:
            if self.table is not None:
                rows = self.table[i0:i1]
                return tuple(rows[k] for k in FIELDS)
            return tuple(self.columns[k][i0:i1] for k in FIELDS)
        except OSError as exc:
            raise UserError(f"{self.path}: cannot read the events ({_read_problem(self, exc)})") from None

    def read(self, i0: int, i1: int) -> np.ndarray:
        try:
            if self.table is not None:
                rows = self.table[i0:i1]
                return to_events(rows["t"], rows["x"], rows["y"], rows["p"], source=str(self.path))
            return to_events(*(self.columns[k][i0:i1] for k in FIELDS), source=str(self.path))
        except OSError as exc:
            raise UserError(f"{self.path}: cannot read the events ({_read_problem(self, exc)})") from None


    def integer(self) -> bool:
        """Whether t, x, y, p all hold integers (or booleans)."""
        if self.table is not None:
            return all(self.table.dtype[k].kind in "biu" for k in FIELDS)
        return all(self.columns[k].dtype.kind in "biu" for k in FIELDS)

    def into_slots(self, slots, chunk: int):
        """Read the events into the decoder process's shared-memory slots (``_worker.Slots``), HDF5
        writing straight into them (native byte order): yields the slots' ``filled`` records, ``chunk`` rows each (fewer if a slot holds
        fewer)."""
        if self.table is not None:
            rec = self.table.dtype.newbyteorder("=")
            per, dts = rec.itemsize, None
        else:
            dts = [self.columns[k].dtype.newbyteorder("=") for k in FIELDS]
            per = sum(d.itemsize for d in dts)
        cap = max(1, min(int(chunk), slots.slot_bytes // per))
        for i0 in range(0, self.n, cap):
            k = min(cap, self.n - i0)
            slot = slots.take()
            try:
                sel = np.s_[i0:i0 + k]
                if dts is None:
                    self.table.read_direct(slots.view(slot, rec, k), sel)
                else:
                    for name, view in zip(FIELDS, slots.columns(slot, dts, k)):
                        self.columns[name].read_direct(view, sel)
            except OSError as exc:
                slots.give_back(slot)
                raise UserError(f"{self.path}: cannot read the events ({_read_problem(self, exc)})") from None
            except BaseException:
                slots.give_back(slot)
                raise
            yield slots.filled(slot, k, rec, FIELDS) if dts is None else slots.filled(slot, k, columns=dts)

def _check_stored(ds, n: int, path) -> None:
    """Refuse a dataset that declares more rows than it stores (HDF5 reads unwritten rows as the
    fill value, so a header claiming billions of events would otherwise stream billions of zeros)."""
    if n == 0:
        return
    try:
        if ds.chunks is None:
            rows = ds.id.get_storage_size() // max(ds.dtype.itemsize, 1)
        else:
            rows = ds.id.get_num_chunks() * int(ds.chunks[0])
    except Exception:   # a layout h5py cannot describe (external storage...): reading will tell
        return
    if rows < n:
        raise UserError(f"{path}: dataset {ds.name} declares {n:,} events but stores data for at most {rows:,}: "
                        f"the file is damaged or its header lies")


def _read_problem(layout: _Layout, exc: OSError) -> str:
    h5py = _h5py()
    for ds in layout.datasets():
        try:
            plist = ds.id.get_create_plist()
            for i in range(plist.get_nfilters()):
                code = plist.get_filter(i)[0]
                if not h5py.h5z.filter_avail(code):
                    if code == ECF_FILTER:
                        return ("compressed with Prophesee's ECF codec: install the hdf5_ecf plugin and set "
                                "HDF5_PLUGIN_PATH, or convert the file to plain HDF5")
                    return f"compressed with HDF5 filter {code}, which is not available here"
        except Exception:
            continue
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return f"damaged HDF5 data: {text[:160]}"


def _open_file(path: Path):
    h5py = _h5py()
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise UserError(f"{path}: not a readable HDF5 file ({text[:160]})") from None


# ------------------------------------------------------------------ decoder side (sandboxed)
def decode(path: str, chunk: int, slots=None):
    """Worker side (runs in the decoder process: HDF5 2.0 loops forever on some damaged files):
    first a dict with the layout, event count, sensor, duration and first/last timestamps, then
    the events, ``chunk`` rows at a time: integer data read by HDF5 straight into the worker's
    shared-memory ``slots`` (``Dataset.read_direct``; the parent packs and checks them out of
    the slot), other data (floats) converted here."""
    p = Path(path)
    with _open_file(p) as f:
        lay = _Layout(f, p)
        sensor, duration = _sensor_from_attrs([lay.holder, f], p)
        info = {"layout": lay.kind, "n": lay.n, "sensor": list(sensor) if sensor else None, "duration": duration,
                "t_first": None, "t_last": None}
        if lay.n:
            first, last = lay.read(0, 1), lay.read(lay.n - 1, lay.n)
            info["t_first"], info["t_last"] = int(first["t"][0]), int(last["t"][0])
            info["xy_first"] = [int(first["x"][0]), int(first["y"][0])]
            info["xy_last"] = [int(last["x"][0]), int(last["y"][0])]
        yield info
        direct = slots is not None and lay.integer()
        if direct:
            yield from lay.into_slots(slots, chunk)
            return
        for i0 in range(0, lay.n, chunk):
            cols = lay.raw_columns(i0, min(lay.n, i0 + chunk))
            if all(c.dtype.kind in "iu" for c in cols):
                yield cols                    # packed and checked by the parent, out of shared memory
            else:
                yield lay.read(i0, min(lay.n, i0 + chunk))   # floats etc.: make_events' checks


def open_hdf5(path: Path) -> Source:
    from neuromap.events.io import DEFAULT_CHUNK_EVENTS, _sandbox

    gen = _sandbox.stream("hdf5", path, DEFAULT_CHUNK_EVENTS, source=str(path), label="HDF5")
    info = next(gen, None)
    if not isinstance(info, dict):
        gen.close()
        raise UserError(f"{path}: internal: the HDF5 decoder sent no description")
    sensor = tuple(info["sensor"]) if info["sensor"] else None

    def chunks(n: int):
        yield from (a for a in gen if not isinstance(a, dict))

    def quick():
        return {"n_events": info["n"], "t_first": info["t_first"], "t_last": info["t_last"],
                "xy_first": info.get("xy_first"), "xy_last": info.get("xy_last")}

    return Source("hdf5", path, sensor or CELEX5_SENSOR, chunks, sensor_from_file=sensor is not None,
                  duration_us=info["duration"], meta={"source": str(path), "encoding": info["layout"]},
                  quick=quick, close=gen.close)


# ------------------------------------------------------------------------------------ writing
class _Writer:
    def __init__(self, path: Path, sensor_size, layout: str = "plain", chunk: int = WRITE_CHUNK):
        h5py = _h5py()
        if layout not in ("plain", "metavision"):
            raise UserError(f"{path}: HDF5 layout must be 'plain' or 'metavision', got {layout!r}")
        self.f = h5py.File(path, "w")
        self.layout = layout
        self.n = 0
        W, H = int(sensor_size[0]), int(sensor_size[1])
        self.f.attrs["geometry"] = f"{W}x{H}"
        self.f.attrs["writer"] = "neuromap"
        if layout == "plain":
            g = self.f.create_group("events")
            g.attrs["sensor_size"] = np.array([W, H], dtype=np.int64)
            self.ds = {k: g.create_dataset(k, shape=(0,), maxshape=(None,), dtype=EVENT_DTYPE[k],
                                           chunks=(chunk,)) for k in FIELDS}
            self.attr_holder = g
        else:
            self.f.attrs["version"] = "1.0"
            g = self.f.create_group("CD")
            self.table = g.create_dataset("events", shape=(0,), maxshape=(None,), dtype=METAVISION_DTYPE,
                                          chunks=(min(chunk, 16384),))
            self.attr_holder = self.f

    def append(self, ev: np.ndarray) -> None:
        if not ev.size:
            return
        n0, n1 = self.n, self.n + ev.size
        if self.layout == "plain":
            for k, ds in self.ds.items():
                ds.resize((n1,))
                ds[n0:n1] = ev[k]
        else:
            rows = np.empty(ev.size, dtype=METAVISION_DTYPE)
            for k in FIELDS:
                rows[k] = ev[k]
            self.table.resize((n1,))
            self.table[n0:n1] = rows
        self.n = n1

    def close(self, duration_us) -> None:
        if duration_us is not None:
            self.attr_holder.attrs["duration_us"] = np.int64(duration_us)
        self.f.close()


def write(rec: Recording, path: Path, layout: str = "plain") -> None:
    # small recordings get small HDF5 chunks (a chunk is allocated whole)
    w = _Writer(path, rec.sensor_size, layout, chunk=int(min(WRITE_CHUNK, max(1, rec.events.size))))
    try:
        for i in range(0, rec.events.size, WRITE_CHUNK * 4):
            w.append(rec.events[i:i + WRITE_CHUNK * 4])
    finally:
        w.close(rec.duration_us)


def write_stream(path: Path, chunks, sensor_size, duration_us, layout: str = "plain") -> None:
    w = _Writer(path, sensor_size, layout)
    try:
        for ch in chunks:
            w.append(ch)
    finally:
        w.close(duration_us)


register(Format("hdf5", (".h5", ".hdf5", ".hdf"), open_hdf5, write, sniff=sniff, write_stream=write_stream,
                description="HDF5 (events/{t,x,y,p} or Metavision CD/events)"))
