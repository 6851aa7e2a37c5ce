"""How often the workflows open a recording: the sensor size comes from the stream's own header
(no separate probe), an explicit ROI costs one streaming pass, an 'auto' ROI two (the activity
map of the whole recording must be known before the frames are cropped)."""
import numpy as np
import pytest

import neuromap.events.io as eio
from neuromap.config import load_model
from neuromap.errors import UserError
from neuromap.events import Recording, make_events
from neuromap.frames.roi import roi_from_arg
from neuromap.preprocess import preprocess_path


@pytest.fixture
def rec_path(tmp_path):
    rng = np.random.default_rng(0)
    n = 20_000
    t = np.sort(rng.integers(0, 400_000, n))
    x = rng.integers(500, 700, n)              # a busy square in the middle of the 1280x800 sensor
    y = rng.integers(300, 500, n)
    p = rng.integers(0, 2, n)
    path = tmp_path / "r.npz"
    eio.write_recording(Recording(make_events(t, x, y, p), (1280, 800), 400_000), path)
    return path


@pytest.fixture
def counted(monkeypatch):
    n = {"open_stream": 0, "probe": 0}
    real_open, real_probe = eio.open_stream, eio.probe

    def open_stream(*a, **k):
        n["open_stream"] += 1
        return real_open(*a, **k)

    def probe(*a, **k):
        n["probe"] += 1
        return real_probe(*a, **k)

    monkeypatch.setattr(eio, "open_stream", open_stream)
    monkeypatch.setattr(eio, "probe", probe)
    return n


@pytest.mark.parametrize("text, opens", [("340,100,600,600", 1), ("auto", 2), (None, 1)])
def test_recording_opened_once_per_pass(rec_path, counted, text, opens):
    cfg = load_model().replace(roi=(340, 100, 600, 600))
    pre = preprocess_path(rec_path, cfg, roi_from_arg(text, cfg.and_block),
                          roi_flag="--roi" if text is not None else None)
    assert counted == {"open_stream": opens, "probe": 0}
    assert pre.n_frames == 10 and pre.n_events == 20_000
    if text == "auto":
        x, y, w, h = pre.roi                       # found where the events are
        assert x <= 600 <= x + w and y <= 400 <= y + h


def test_an_roi_outside_the_sensor_is_named_by_its_flag(rec_path, counted):
    cfg = load_model()
    with pytest.raises(UserError, match=r"^--roi 900,100,600,600 lies outside the 1280x800 sensor$"):
        preprocess_path(rec_path, cfg, roi_from_arg("900,100,600,600", cfg.and_block), roi_flag="--roi")
    with pytest.raises(UserError, match="multiple of the 10x10"):
        roi_from_arg("0,0,605,600", cfg.and_block)     # syntax and block size: before anything is opened
    assert counted["open_stream"] == 1
