"""``make fuzz``: a fuzzing campaign over every recording reader and the model/profile loaders.

Seeded random mutations (tests/test_fuzz_io.py's ``mutate``: bit flips, interesting integers,
truncation, insertion, deletion, duplication; text edits for CSV and TOML) of a real-shaped corpus
(tests/nm_fuzz.py: every format as neuromap writes it, Prophesee RAW files with the header lines
Gen3 and Gen4.1 cameras write, the shipped model and energy profiles) and of the crafted hostile
inputs of tests/nm_crafted.py, for ``--minutes`` (default 5). An input is handled when it reads or
raises UserError; anything else (another exception, a hang past ``--timeout`` seconds, which also
ends the campaign since a hang in a C library cannot be interrupted) is a crash:
the input is kept in ``--crashes`` (default fuzz-crashes/) with its traceback, to be copied into
tests/fuzz_corpus/ where tests/test_fuzz_loaders.py replays it as a regression test. Prints the
number of inputs tried per target and the crashes; exits 1 if there was any.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))


class _Watchdog:
    """A hang inside a C library cannot be interrupted from Python: past ``timeout`` seconds on
    one input, report it (kept as a crash) and end the campaign with exit code 1."""

    def __init__(self, timeout: float):
        import threading

        self.timeout, self.started, self.current = timeout, None, None
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        while True:
            time.sleep(1.0)
            if self.started is not None and time.time() - self.started > self.timeout:
                keep, data = self.current
                keep.parent.mkdir(parents=True, exist_ok=True)
                keep.write_bytes(data)
                print(f"fuzz: HANG (> {self.timeout} s) on {keep.name}: kept {keep}; stopping", flush=True)
                os._exit(1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=int(time.time()) % 100_000)
    ap.add_argument("--timeout", type=int, default=20, help="seconds per input before it counts as a hang")
    ap.add_argument("--crashes", default="fuzz-crashes")
    args = ap.parse_args(argv)

    import numpy as np

    import nm_crafted
    import nm_fuzz
    from test_fuzz_io import mutate
    from neuromap.events.io import _sandbox

    _sandbox.TIMEOUT_S = max(2.0, args.timeout / 2)
    base = "/dev/shm" if os.access("/dev/shm", os.W_OK) else None
    rng = np.random.default_rng(args.seed)
    tried, crashes = {}, []
    dog = _Watchdog(args.timeout)
    with tempfile.TemporaryDirectory(prefix="neuromap-fuzz-", dir=base) as d:
        d = Path(d)
        corpus = nm_fuzz.recording_corpus(d) + nm_fuzz.loader_corpus(d)
        small = d / "crafted"
        small.mkdir()
        for name in ("span_2e61", "duration_2e61", "coords_outside", "claims_billions_npz", "claims_billions_csv"):
            corpus.append(nm_crafted.CASES[name][0](small))
        datas = [(p, p.read_bytes()) for p in corpus]
        t_end = time.time() + 60 * args.minutes
        i = 0
        print(f"fuzz: seed {args.seed}, {len(datas)} corpus files, {args.minutes:g} min", flush=True)
        while time.time() < t_end:
            src, data = datas[i % len(datas)]
            i += 1
            text = src.suffix in (".csv", ".toml")
            m = mutate(data, rng, text=text)
            target = d / f"in-{src.name}"
            target.write_bytes(m)
            dog.current = (Path(args.crashes) / f"{src.stem}-hang{src.suffix}", m)
            dog.started = time.time()
            kind, detail = nm_fuzz.try_input(target)
            dog.started = None
            if i % 500 == 0:
                print(f"fuzz: {i:,} inputs, {len(crashes)} crash(es)", flush=True)
            key = src.name.split("-")[0] if src.suffix == ".toml" else src.name
            tried[key] = tried.get(key, 0) + 1
            if kind == "crash":
                out = Path(args.crashes)
                out.mkdir(parents=True, exist_ok=True)
                h = hashlib.sha1(m).hexdigest()[:12]
                keep = out / f"{src.stem}-{h}{src.suffix}"
                keep.write_bytes(m)
                keep.with_suffix(keep.suffix + ".txt").write_text(detail)
                crashes.append(keep)
                print(f"fuzz: CRASH on a mutation of {src.name}: kept {keep}\n{detail.splitlines()[-1]}", flush=True)
    total = sum(tried.values())
    print(f"fuzz: {total:,} inputs tried: " + ", ".join(f"{k} {v:,}" for k, v in sorted(tried.items())))
    print(f"fuzz: {len(crashes)} crash(es)" + (f", kept in {args.crashes}/" if crashes else ""))
    return 1 if crashes else 0


if __name__ == "__main__":
    sys.exit(main())
