"""Shared fixtures. The synthetic recordings are rendered once per test session (a 12 s
one-leg-at-a-time training video and a re-cut tripod), written to a temporary folder."""
import os
import zlib

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def demo_recordings(tmp_path_factory):
    """{'train': path, 'tripod': path}: a default training recording and its re-cut tripod."""
    from neuromap.events.io import write_recording
    from neuromap.events.synth import recut, synthesize
    from neuromap.events.truth import save_truth

    d = tmp_path_factory.mktemp("recordings")
    rec, truth = synthesize("train", loops=1, seed=11, noise_hz=0.5)
    paths = {"train": d / "train.npz", "tripod": d / "tripod.npz"}
    with pytest.MonkeyPatch.context() as mp:
        # neuromap's npz writer (np.savez_compressed: zipfile deflates at zlib's default level, 6)
        # writes these two files at level 1: the same archive of deflated .npy members for every
        # reader, 2-3 % larger, written in ~4.5 s instead of ~15 s (8 M and 16 M events, one core)
        mp.setattr(zlib, "Z_DEFAULT_COMPRESSION", 1)
        write_recording(rec, paths["train"])
        trec, ttruth = recut(rec, truth, "tripod", loops=2)
        write_recording(trec, paths["tripod"])
    save_truth(truth, paths["train"])
    save_truth(ttruth, paths["tripod"])
    return paths


@pytest.fixture(scope="session")
def trained_model(demo_recordings, tmp_path_factory):
    """A model directory trained with the numpy backend on ``demo_recordings['train']``."""
    from neuromap.cli import main

    out = tmp_path_factory.mktemp("model") / "m"
    assert main(["train", str(demo_recordings["train"]), "--out", str(out), "--roi", "auto", "--quiet"]) == 0
    return out


@pytest.fixture(scope="session")
def tripod_run(trained_model, demo_recordings, tmp_path_factory):
    """A run directory: ``neuromap imitate`` (in this process) of ``demo_recordings['tripod']`` with
    ``trained_model``, made once for the session. Tests only read it (copy it to change it)."""
    from neuromap.cli import main

    out = tmp_path_factory.mktemp("tripod_run") / "run"
    assert main(["imitate", str(demo_recordings["tripod"]), "--model", str(trained_model), "--out", str(out)]) == 0
    return out
