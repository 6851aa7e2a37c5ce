"""Fuzzing beyond tests/test_fuzz_io.py (issue 13, item 6): the model and energy-profile loaders,
Prophesee files shaped as Gen3 and Gen4.1 cameras write them, and the regression corpus
(tests/fuzz_corpus/: inputs that once crashed a reader or a loader, found by ``make fuzz``).
Every input must read or raise UserError, nothing else."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

import nm_fuzz
from test_fuzz_io import mutate
from neuromap.events.io import _sandbox

N_MUTATIONS = 1_000
CORPUS = Path(__file__).parent / "fuzz_corpus"


@pytest.fixture(scope="module")
def scratch():
    base = "/dev/shm" if os.access("/dev/shm", os.W_OK) else None
    with tempfile.TemporaryDirectory(prefix="neuromap-fuzz-", dir=base) as d:
        yield Path(d)


@pytest.fixture(autouse=True)
def short_decoder_timeout(monkeypatch):
    monkeypatch.setattr(_sandbox, "TIMEOUT_S", 5.0)


def _campaign(srcs, scratch: Path, seed: int, n: int):
    rng = np.random.default_rng(seed)
    counts = {"ok": 0, "user_error": 0}
    for i in range(n):
        src = srcs[i % len(srcs)]
        target = scratch / f"in-{src.name}"
        target.write_bytes(mutate(src.read_bytes(), rng, text=src.suffix in (".toml", ".csv")))
        kind, detail = nm_fuzz.try_input(target)
        assert kind != "crash", f"{src.name}, mutation {i} (seed {seed}):\n{detail}"
        counts[kind] += 1
    return counts


@pytest.mark.parametrize("which,seed", [("model", 11), ("profile", 12)])
def test_fuzz_model_and_profile_loaders(scratch, which, seed):
    srcs = [p for p in nm_fuzz.loader_corpus(scratch) if p.name.startswith(which)]
    counts = _campaign(srcs, scratch, seed, N_MUTATIONS)
    # mutations reach past the TOML parser into the validation, and some still load
    assert counts["ok"] > 0 and counts["user_error"] > 0, counts


@pytest.mark.parametrize("name,seed", [("gen3_evt2.raw", 13), ("gen41_evt3.raw", 14)])
def test_fuzz_camera_shaped_raw(scratch, name, seed):
    src = [p for p in nm_fuzz.recording_corpus(scratch) if p.name == name]
    counts = _campaign(src, scratch, seed, N_MUTATIONS)
    assert counts["ok"] > 0 and counts["user_error"] > 0, counts


def test_fuzz_regression_corpus():
    files = sorted(p for p in CORPUS.iterdir() if p.suffix != ".txt" and p.name != "README.md")
    assert files, "tests/fuzz_corpus/ holds the inputs make fuzz found"
    for p in files:
        kind, detail = nm_fuzz.try_input(p)
        assert kind == "user_error", f"{p.name}: {kind}\n{detail}"
