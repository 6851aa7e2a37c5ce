"""``neuromap info REC``: what a recording holds (format, sensor, duration, events, rate), read
from its header or streamed chunk by chunk, never loaded whole (:func:`neuromap.events.io.probe`)."""
from __future__ import annotations

import json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("info", help="describe a recording without loading it",
                              description=__doc__.splitlines()[0])
    p.add_argument("recording", help="event file (.npz, .csv, .h5/.hdf5, .aedat4, .dat, .raw)")
    p.add_argument("--json", action="store_true", help="print the probe result as JSON")
    p.add_argument("--check", action="store_true",
                   help="decode and validate every event (npz and HDF5 are otherwise described from "
                        "their headers and first/last events)")
    p.set_defaults(func=run)


def _rate(hz: float) -> str:
    for unit, scale in (("M", 1e6), ("k", 1e3)):
        if hz >= scale:
            return f"{hz / scale:.3g} {unit}events/s"
    return f"{hz:.3g} events/s"


def format_info(info: dict) -> str:
    w, h = info["sensor_size"]
    enc = info.get("encoding")
    fmt = info["format"] + (f" ({enc})" if enc and enc != info["format"] else "")
    src = info.get("sensor_source", "file" if info["sensor_from_file"] else "events")
    note = info.get("sensor_note")
    sensor = f"{w}x{h}" + {"file": f" ({note})" if note else "", "--sensor": " (--sensor)",
                           "events": f" (not in the file; {note or 'from the events'})"}[src]
    rows = [
        ("file", info["path"]),
        ("format", fmt),
        ("sensor", sensor),
        ("duration", f"{info['duration_s']:.6g} s from t = 0; events span {info['span_s']:.6g} s"),
        ("events", f"{info['n_events']:,}"),
        ("rate", f"{_rate(info['rate_hz'])} from t = 0; {_rate(info['span_rate_hz'])} over the span"),
        ("first/last", f"{info['t_first']:,} / {info['t_last']:,} us"),
    ]
    if "t_origin_us" in info:
        rows.append(("time origin", f"{info['t_origin_us']:,} us (subtracted: wall clock or --t0 first)"))
    return "\n".join(f"{k:<11} {v}" for k, v in rows)


def run(args) -> int:
    from neuromap.events.io import probe

    info = probe(args.recording, check=args.check)
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        print(format_info(info))
    return 0
