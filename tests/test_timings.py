"""Timings other than the population's drawn ones (slow leg cycles, long pauses, cycles longer than
the refractory period) and the reports that must name the real cause when they fail:

* ``--roi auto`` measures the robot's extent on long, sparse recordings (the window of 16 px
  means, :func:`neuromap.frames.roi.activity_extent`), and says so when it cannot;
* a leg estimator refusal caused by background noise says noise, not "two legs at once";
* a training that fails only because a neuron fired again inside its own movement (a movement
  longer than the refractory period) says that, not "check the labels";
* ``--labels truth`` reports movements that never lit I10 as unseen, with no confidence for legs
  whose label no lit frame carries.
"""
from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from nm_cli import run_main

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.events.synth import save
from neuromap.events.synth.population import draw_robot, scaled
from neuromap.events.synth.robot import Robot, load_robot, render_robot
from neuromap.events.truth import MOVEMENT_DTYPE
from neuromap.frames.roi import activity_extent, activity_map, auto_roi_from_activity, pooling_for_extent

WIN = 40_000
#: The robot of tests/test_train_truth.py: the default robot at 0.4 on a 346x260 DAVIS, little noise.
SMALL = Robot(name="small", geometry=scaled(load_robot("default").geometry, 0.4), sensor=(346, 260), noise_hz=0.2)


def run_cli(*args):
    """``neuromap ARGS`` through ``neuromap.cli.main`` in this process (``nm_cli.run_main``: exit code
    and stderr as the real command gives them, without an interpreter start each)."""
    return run_main(*args)


def one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


def window_of(rob: Robot, rec):
    """(extent, pooling, roi) that --roi auto finds for a rendered recording of ``rob``."""
    a = activity_map(rec.events, rec.sensor_size, WIN)
    E = activity_extent(a, rec.sensor_size)
    p = pooling_for_extent(E, rec.sensor_size)
    return E, p, auto_roi_from_activity(a, rec.sensor_size, p["roi_size"], p["and_block"])


def robot_outside(rob: Robot, roi) -> float:
    """How far (px) the disc the robot covers reaches outside ``roi`` (<= 0: inside)."""
    (cx, cy), R = rob.centre, rob.extent_px() / 2
    x, y, w, h = roi
    return max(x - (cx - R), cx + R - (x + w), y - (cy - R), cy + R - (y + h))


# ------------------------------------------------------------------------ 1. the automatic region
#: Population robots on the 346x260 DAVIS (the smallest robots, the fewest pixels to measure) at
#: slow cycles and long pauses; (19, 2, 3) is the issue's: the 8 px cells found 28.8 px (3 cells above
#: the background) and a 60x60 region in a corner of the sensor.
SLOW = [(19, 2.0, 3.0), (15, 2.0, 3.0), (17, 4.0, 3.0)]


@pytest.mark.parametrize("seed, cycle, pause", SLOW)
def test_auto_region_holds_the_robot_at_slow_cycles_and_long_pauses(seed, cycle, pause):
    rob = replace(draw_robot(seed), cycle_s=cycle, pause_s=pause)
    rec, _ = render_robot(rob, "train", 1, seed)
    E, p, roi = window_of(rob, rec)
    true = rob.extent_px()
    assert 0.8 * true <= E <= 1.35 * true, (E, true)
    assert p["roi_size"] >= true                          # the window can hold the robot ...
    assert robot_outside(rob, roi) <= 0.05 * true, (roi, rob.centre, true)   # ... and does


def test_no_robot_above_the_background_is_an_error_that_says_so():
    # a long recording of background activity only: 4 Hz per pixel with the synth's log-normal
    # spread of the per-pixel rate, 750 frames (30 s), nothing moving
    rng = np.random.default_rng(3)
    W, H = 346, 260
    rate = 4.0 * np.exp(0.23 * rng.standard_normal((H, W)) - 0.23 ** 2 / 2)
    a = rng.binomial(750, 1 - np.exp(-rate * 0.04))
    with pytest.raises(UserError, match="cannot find the robot's extent") as e:
        activity_extent(a, (W, H))
    assert "--roi X,Y,W,H" in str(e.value) and "\n" not in str(e.value)
    assert activity_extent(a, (W, H), required=False) is None


def test_train_on_a_recording_without_a_visible_robot_names_the_extent(tmp_path):
    rng = np.random.default_rng(4)
    W, H, T = 346, 260, 6_000_000                       # 6 s of 3 Hz background activity, no robot
    n = rng.poisson(3.0 * W * H * T / 1e6)
    ev = np.zeros(n, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, T, n))
    ev["x"], ev["y"], ev["p"] = rng.integers(0, W, n), rng.integers(0, H, n), 1
    path = tmp_path / "noise.npz"
    np.savez(path, t=ev["t"], x=ev["x"], y=ev["y"], p=ev["p"], sensor_size=np.array([W, H]))
    res = run_cli("train", path, "--out", tmp_path / "m", "--roi", "auto", "--quiet")
    assert res.returncode == 2, res.stderr
    line = one_error_line(res)
    assert "cannot find the robot's extent" in line and "two separate places" not in line, line
    assert not (tmp_path / "m").exists()


def test_background_noise_in_i10_is_named_as_noise_not_two_legs():
    from neuromap.task.leg_clusters import estimate

    rng = np.random.default_rng(5)
    i10 = rng.random((300, 60, 60)) < 0.02             # ~72 scattered lit cells in every frame
    with pytest.raises(UserError, match="background activity lighting Andpool blocks") as e:
        estimate(i10, 0.04)
    assert "two separate places" not in str(e.value)
    two = np.zeros((300, 60, 60), bool)                 # two legs moving together: still that message
    two[:, 10:13, 10:13] = two[:, 40:43, 40:43] = True
    with pytest.raises(UserError, match="two separate places move at once"):
        estimate(two, 0.04)


# ------------------------------------------------------------ 2. movements longer than refractory
def test_repeat_spikes_are_second_spikes_of_the_right_neuron_in_its_own_movement():
    from neuromap.config import load_model
    from neuromap.task.metrics import score
    from neuromap.task.training import repeat_spikes, timing_limits

    dt = 0.04
    mv = np.array([(1, 400_000, 4_400_000), (2, 5_200_000, 6_000_000)], dtype=MOVEMENT_DTYPE)  # 4 s, 0.8 s
    s = np.zeros((200, 6), bool)
    s[20, 0] = s[90, 0] = True          # leg 1's match and a second spike inside its movement
    s[140, 1] = True                    # leg 2's match
    s[50, 2] = True                     # a wrong neuron
    s[180, 0] = True                    # leg 1's neuron outside every movement
    assert score(s, mv, dt).false_spikes == 3
    assert repeat_spikes(s, mv, dt) == [1, 0, 0, 0, 0, 0]
    lim = timing_limits(mv, load_model("hexapod_gait"))
    assert lim["movements_longer_than_refractory"] == 1 and lim["longest_movement_s"] == 4.0
    assert lim["refractory_s"] == 2.0


def test_unconverged_message_blames_labels_only_when_something_else_failed():
    from neuromap.commands.train import unconverged_reason

    timing = {"refractory_s": 2.0, "latency_s": 0.12, "longest_movement_s": 4.0, "movements_longer_than_refractory": 6,
              "movements": 6}
    last = {"movements": 6, "hits": 6, "false_spikes": 2, "repeat_spikes": 2, "repeat_spikes_per_leg": [0, 0, 0, 0, 1, 1]}
    only_repeats = SimpleNamespace(per_loop=[last], timing=timing, label_report={"source": "estimator: clusters"})
    why = unconverged_reason(only_repeats)
    assert "refractory period" in why and "leg 5: 1, leg 6: 1" in why and "Check the labels" not in why
    missed = SimpleNamespace(per_loop=[{**last, "hits": 5, "false_spikes": 3}], timing=timing,
                             label_report={"source": "estimator: clusters"})
    assert "Check the labels" in unconverged_reason(missed)
    truth = SimpleNamespace(per_loop=[{**last, "hits": 5}], timing=timing, label_report={"source": "truth"})
    assert "Check the labels" not in unconverged_reason(truth) and "ground truth" in unconverged_reason(truth)


def test_cycle_longer_than_the_refractory_period_is_reported_as_such(tmp_path):
    # 3 s movements, the model's refractory period 2 s: the right neuron fires again in its movement
    rec, truth = render_robot(replace(SMALL, cycle_s=3.0, pause_s=0.3), "train", 1, 5)
    path = save(rec, truth, tmp_path / "slow.npz")[0]
    res = run_cli("train", path, "--out", tmp_path / "m", "--roi", "auto", "--quiet", "--max-loops", "3")
    assert res.returncode == 4, res.stderr
    line = one_error_line(res)
    assert "second spike of the right neuron within its own movement" in line, line
    assert "longer than the model's 2 s refractory period" in line and "Check the labels" not in line, line
    assert "the longest 3.00 s" in line, line
    assert "6/6 movements" in res.stderr                 # the labels were right, and the output says so


# ---------------------------------------------------------------------- 3. --labels truth report
def test_truth_labels_report_unseen_movements_not_wrong_ones():
    from neuromap.commands.train import label_lines
    from neuromap.config import load_model
    from neuromap.task.labels import from_truth, label_report

    cfg = load_model("hexapod_gait")
    T = 300
    mv = np.array([(k, (k - 1) * 2_000_000, (k - 1) * 2_000_000 + 1_000_000) for k in range(1, 7)],
                  dtype=MOVEMENT_DTYPE)
    flat = np.zeros((T, 3600), bool)
    for k in (1, 2, 3):                                 # legs 4-6 never light I10
        a = (k - 1) * 50
        flat[a + 5:a + 20, k] = True
    lab = from_truth(SimpleNamespace(n_frames=T, flat=flat), cfg, mv)
    assert [d["confidence"] for d in lab.per_leg] == [1.0, 1.0, 1.0, None, None, None]
    rep = label_report(lab, flat.any(axis=1), cfg.dt, mv)
    assert rep["movements_right"] == 3 and rep["movements_unseen"] == 3 and rep["unseen_legs"] == [4, 5, 6]
    text = label_lines(rep)
    assert "the labels are the ground truth" in text and "against the ground truth" not in text
    assert "legs 4, 5, 6) lit no I10 pixel" in text and "/1.00" not in text.split("4: ")[1], text
