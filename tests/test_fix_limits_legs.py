"""A training recording whose lit I10 places come in groups that move together (several legs at
once: a tripod) is refused for what it is, not blamed on background noise; real noise (one leg at
a time on a noisy sensor) still gets the noise message."""
from __future__ import annotations

import numpy as np
import pytest
from nm_cli import run_main

from neuromap.errors import UserError
from neuromap.events.synth import save
from neuromap.events.synth.population import scaled
from neuromap.events.synth.robot import Robot, load_robot, render_robot

SMALL = Robot(name="small", geometry=scaled(load_robot("default").geometry, 0.4), sensor=(346, 260), noise_hz=0.2)
LEGS = "several legs move at the same time"
NOISE = "background activity lighting Andpool blocks"


def _refusal(path, tmp_path) -> str:
    """``neuromap train PATH`` through ``neuromap.cli.main`` in this process (``nm_cli.run_main``: exit
    code and stderr as the real command gives them, without an interpreter start each)."""
    out = tmp_path / "m"
    r = run_main("train", path, "--out", out, "--quiet")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert not out.exists()
    return lines[0]


def _tripod_message(line: str) -> None:
    assert LEGS in line and "one leg at a time" in line and "training gait" in line, line
    assert NOISE not in line and "noise" not in line and "denoise" not in line, line
    assert "--labels truth" not in line, line     # truth labels give a frame one leg: no help here


def test_tripod_recut_at_low_noise_is_refused_as_legs_moving_together(demo_recordings, tmp_path):
    _tripod_message(_refusal(demo_recordings["tripod"], tmp_path))


@pytest.mark.parametrize("seed", [1, 2])
def test_rendered_tripod_is_refused_as_legs_moving_together(seed, tmp_path):
    rec, truth = render_robot(SMALL, "tripod", 1, seed)
    _tripod_message(_refusal(save(rec, truth, tmp_path / "tripod.npz")[0], tmp_path))


def test_one_leg_at_a_time_on_a_noisy_sensor_is_still_named_noise():
    """12 Hz per pixel: a median lit frame shows two places (the moving foot and a noise block);
    before, this was taken for two legs moving at once (measured on seeds 1 and 3; seeds 2 and 4
    are labelled)."""
    from dataclasses import replace

    from neuromap.config import load_model
    from neuromap.preprocess import preprocess
    from neuromap.task.leg_clusters import estimate

    rec, _ = render_robot(replace(SMALL, noise_hz=12.0), "train", 1, 1, pause_s=0.3)
    cfg = load_model()
    with pytest.raises(UserError) as e:
        estimate(preprocess(rec, cfg, "auto").i10, cfg.dt)
    line = str(e.value)
    assert NOISE in line and "denoise the recording" in line and LEGS not in line, line


def _foot(i10, t, x, y):
    i10[t, y:y + 2, x:x + 2] = True


def test_places_that_move_like_feet_are_legs_scattered_single_frame_places_are_noise():
    from neuromap.task.leg_clusters import estimate

    rng = np.random.default_rng(7)
    T = 240
    together = np.zeros((T, 60, 60), bool)
    noisy = np.zeros((T, 60, 60), bool)
    for t in range(T):
        k = t % 40
        if k < 25:                                   # a movement: feet sweep one cell every 2 frames
            for x0, y0 in ((10, 10), (10, 45), (45, 28)):
                _foot(together, t, x0 + k // 2, y0)
            _foot(noisy, t, 20 + k // 2, 20)         # one foot ...
        for _ in range(rng.integers(1, 3)):          # ... and 1-2 noise blocks lit for one frame
            y, x = rng.integers(0, 60, 2)
            noisy[t, y, x] = True
    with pytest.raises(UserError) as e:
        estimate(together, 0.04)
    assert LEGS in str(e.value) and NOISE not in str(e.value), e.value
    with pytest.raises(UserError) as e:
        estimate(noisy, 0.04)
    assert NOISE in str(e.value) and LEGS not in str(e.value), e.value
