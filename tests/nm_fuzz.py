"""Fuzzing helpers shared by tests/test_fuzz_loaders.py and ``make fuzz`` (scripts/fuzz.py), not a
test module: seeded real-shaped corpora (files as cameras and neuromap write them, the shipped
model and energy profiles) and one ``try_input`` that says whether an input was handled (a
UserError or a clean read) or crashed (anything else)."""
from __future__ import annotations

import traceback
from pathlib import Path

import numpy as np

from neuromap.errors import UserError

#: Header lines as Prophesee cameras write them (see tests/test_io.py).
GEN3_EVT2_HEADER = (b"% date 2020-09-04 12:37:48\n% evt 2.0\n% firmware_version 3.3.0\n% integrator_name Prophesee\n"
                    b"% plugin_name hal_plugin_gen3_fx3\n% serial_number 00001066\n% system_ID 28\n% end\n")
GEN41_EVT3_HEADER = (b"% camera_integrator_name Prophesee\n% date 2021-03-24 15:04:31\n% evt 3.0\n"
                     b"% generation 4.1\n% integrator_name Prophesee\n% plugin_integrator_name Prophesee\n"
                     b"% plugin_name hal_plugin_gen41_evk3\n% serial_number 00ca0009\n% system_ID 48\n% end\n")


def evt3_words(t, x, y, p) -> bytes:
    words, step = [0x8000], 0
    for ti, xi, yi, pi in zip(t, x, y, p):
        while step < int(ti) >> 12:
            step += 1
            words.append(0x8000 | (step & 0xFFF))
        words += [0x6000 | (int(ti) & 0xFFF), int(yi), 0x2000 | (int(pi) << 11) | int(xi)]
    return np.array(words, "<u2").tobytes()


def recording_corpus(d: Path) -> list[Path]:
    """Small valid files of every format and encoding, camera-shaped where a camera writes them."""
    from neuromap.events import Recording, io, make_events
    from neuromap.events.io import hdf5, prophesee

    d = Path(d)
    rng = np.random.default_rng(0)
    n = 60
    t = np.sort(rng.integers(0, 20_000, n))
    ev = make_events(t, rng.integers(0, 640, n), rng.integers(0, 480, n), rng.integers(0, 2, n))
    rec = Recording(ev, (640, 480), 25_000)
    out = []
    for ext in (".npz", ".csv", ".h5", ".aedat4", ".dat"):
        out.append(d / f"rec{ext}")
        io.write_recording(rec, out[-1])
    out.append(d / "rec_stored.npz")
    np.savez(out[-1], t=ev["t"], x=ev["x"], y=ev["y"], p=ev["p"], sensor_size=np.array([640, 480]))
    out.append(d / "rec_metavision.hdf5")
    hdf5.write(rec, out[-1], layout="metavision")
    tmp = d / "tmp.raw"
    io.write_recording(Recording(ev, (640, 480), None), tmp)
    data = tmp.read_bytes()
    body = prophesee._header_lines(data, stop_at_end=True)[1]
    out.append(d / "gen3_evt2.raw")
    out[-1].write_bytes(GEN3_EVT2_HEADER + data[body:])
    tmp.unlink()
    out.append(d / "gen41_evt3.raw")
    out[-1].write_bytes(GEN41_EVT3_HEADER + evt3_words(ev["t"] + 11_700_000, ev["x"], ev["y"], ev["p"]))
    return out


def loader_corpus(d: Path) -> list[Path]:
    """The shipped model and every shipped energy profile, as TOML files to mutate."""
    from neuromap.config import load_model  # noqa: F401  (the loaders these files go to)

    root = Path(__file__).resolve().parent.parent
    d = Path(d)
    out = []
    for src in [root / "models" / "hexapod_gait.toml"] + sorted((root / "energy").glob("*.toml")):
        kind = "model" if src.parent.name == "models" else "profile"
        p = d / f"{kind}-{src.name}"
        p.write_bytes(src.read_bytes())
        out.append(p)
    return out


def load(path: Path):
    """Read ``path`` the way the commands do (recordings: read + probe; TOML: its loader)."""
    from neuromap.events import io

    name = path.name[3:] if path.name.startswith("in-") else path.name   # a mutated copy
    if name.startswith("model-"):
        from neuromap.config import load_model

        return load_model(path)
    if name.startswith("profile-"):
        from neuromap.energy.profile import load_profile

        return load_profile(path)
    io.read_recording(path)
    return io.probe(path)


def try_input(path: Path) -> tuple[str, str]:
    """``("ok"|"user_error"|"crash", detail)`` for one input."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load(path)
        return "ok", ""
    except UserError as exc:
        return "user_error", str(exc)
    except BaseException as exc:  # noqa: B902 - anything else is a crash
        if isinstance(exc, KeyboardInterrupt) and not isinstance(exc, TimeoutError):
            raise
        return "crash", "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))[-3000:]
