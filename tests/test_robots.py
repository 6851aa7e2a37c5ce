"""Robots as data (models/robots/*.toml), the random population, and `neuromap synth --robot`."""
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nm_cli import run_main

from neuromap.errors import UserError
from neuromap.events.synth import synthesize
from neuromap.events.synth.hexapod import HexapodGeometry
from neuromap.events.synth.population import draw_robot, load_population
from neuromap.events.synth.robot import (SENSORS, Robot, foot_clearance, load_robot, render_robot, robot_from_dict,
                                         robot_to_toml_dict, swept_reach)
from neuromap.frames.roi import pooling_for_extent


def test_default_robot_file_is_todays_robot_bit_for_bit():
    rob = load_robot("default")
    assert rob.geometry == HexapodGeometry() and rob.cycle_s == 1.2 and rob.pause_s == 0.8
    assert rob.sensor == (1280, 800) and rob.centre is None and rob.leg_order == (1, 2, 3, 4, 5, 6)
    a, ta = render_robot(rob, "1,4", 1, 3)
    b, tb = synthesize("1,4", loops=1, seed=3)
    assert np.array_equal(a.events, b.events) and np.array_equal(ta.movements, tb.movements)
    assert ta.params["robot"]["name"] == "default"


def test_population_file_gives_every_range_a_reason():
    pop = load_population()
    assert set(pop.choices["sensor"]) == set(SENSORS)
    assert pop.ranges["cycle_s"] == (0.8, 2.0) and pop.ranges["pause_s"] == (0.0, 1.5)
    assert pop.ranges["noise_hz"] == (0.0, 5.0)
    assert all(isinstance(w, str) and len(w) > 10 for w in pop.reasons.values())


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_drawn_robots_lie_in_their_ranges_and_fit_the_sensor(seed):
    pop = load_population()
    rob = draw_robot(seed, pop)
    assert draw_robot(seed, pop) == rob                       # a pure function of the seed
    R = pop.ranges
    assert R["cycle_s"][0] - 1e-3 <= rob.cycle_s <= R["cycle_s"][1] + 1e-3
    assert R["pause_s"][0] - 1e-3 <= rob.pause_s <= R["pause_s"][1] + 1e-3
    assert sorted(rob.leg_order) == [1, 2, 3, 4, 5, 6]
    assert R["noise_hz"][0] <= rob.noise_hz <= R["noise_hz"][1]
    assert rob.sensor in SENSORS.values() and rob.geometry.body_shape in pop.choices["shape"]
    W, H = rob.sensor
    reach = swept_reach(rob.geometry)
    assert reach <= rob.centre[0] <= W - reach and reach <= rob.centre[1] <= H - reach
    frac = 2 * reach / min(rob.sensor)
    assert R["extent_fraction"][0] - 1e-6 <= frac <= R["extent_fraction"][1] + 1e-6
    assert foot_clearance(rob.geometry) >= pop.foot_clearance
    # a robot file written from it loads back to the same robot
    assert robot_from_dict(robot_to_toml_dict(rob)) == rob


@given(st.floats(20, 900), st.sampled_from(sorted(SENSORS.values())))
def test_pooling_keeps_i10_60x60_inside_the_sensor(extent, sensor):
    p = pooling_for_extent(extent, sensor)
    assert p["roi_size"] == 60 * p["and_block"] <= min(sensor)
    assert p["body_and_block"] * p["body_or_block"] == p["and_block"]
    if 1.15 * extent <= 60 * (min(sensor) // 60):
        assert p["roi_size"] >= 1.15 * extent                 # the window holds the robot


def test_bad_robot_files_are_user_errors():
    for d, frag in [({"body": {"shape": "circle"}}, "shape"), ({"legs": {"femur_length": -3.0}}, "femur_length"),
                    ({"motion": {"leg_order": [1, 2, 3]}}, "leg_order"), ({"wings": {}}, "unknown"),
                    ({"camera": {"sensor": "kinect"}}, "sensor"), ({"pose": {"centre": [5000, 10]}}, "outside")]:
        with pytest.raises(UserError, match=frag):
            robot_from_dict(d)


def run_cli(*args):
    """``neuromap synth ...`` through ``neuromap.cli.main`` in this process (``nm_cli.run_main``: exit
    code and stderr as the real command gives them, without an interpreter start each)."""
    return run_main(*args)


def test_synth_random_robot_records_the_robot_drawn(tmp_path):
    out = tmp_path / "r.npz"
    res = run_cli("synth", out, "--robot", "random", "--seed", "7", "--gait", "1", "--noise-hz", "0.05")
    assert res.returncode == 0, res.stderr
    truth = json.loads((tmp_path / "r.truth.json").read_text())
    rob = draw_robot(7)
    assert truth["params"]["robot"]["camera"]["sensor"] == list(rob.sensor)
    assert truth["params"]["robot"]["camera"]["noise_hz"] == 0.05          # the option overrides the draw
    assert truth["params"]["sensor_size"] == list(rob.sensor)
    assert math.isclose(truth["pose"]["rotation_rad"], math.radians(rob.rotation_deg))
    # the recorded robot renders the same recording again from a robot file
    import tomli_w
    f = tmp_path / "robot.toml"
    f.write_text(tomli_w.dumps(truth["params"]["robot"]))
    out2 = tmp_path / "r2.npz"
    assert run_cli("synth", out2, "--robot", f, "--seed", "7", "--gait", "1").returncode == 0
    a, b = np.load(out), np.load(out2)
    assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_synth_pause_and_cycle_options(tmp_path):
    out = tmp_path / "p.npz"
    assert run_cli("synth", out, "--gait", "1|2", "--pause", "0.1", "--cycle", "1.8").returncode == 0
    m = json.loads((tmp_path / "p.truth.json").read_text())["movements"]
    assert [x["end_us"] - x["start_us"] for x in m] == [1_800_000, 1_800_000]
    assert m[1]["start_us"] - m[0]["end_us"] == 100_000


def test_each_drawn_robot_has_its_own_tread_per_leg():
    from neuromap.events.synth.population import tread_seeds

    assert HexapodGeometry().tread_seeds == (1, 2, 3, 4, 5, 6) == load_robot("default").geometry.tread_seeds
    seen = set()
    for s in range(30):
        t = draw_robot(s).geometry.tread_seeds
        assert t == tread_seeds(s) == draw_robot(s).geometry.tread_seeds and len(set(t)) == 6
        assert all(isinstance(v, int) and 0 <= v < 2 ** 31 for v in t)
        seen |= set(t)
    assert len(seen) == 180                                     # no leg of two robots shares a tread
    rob = draw_robot(7)
    assert robot_to_toml_dict(rob)["legs"]["tread_seeds"] == list(rob.geometry.tread_seeds)


def test_the_tread_seeds_are_what_the_renderer_draws():
    from dataclasses import replace

    rob = load_robot("default")
    a, _ = render_robot(rob, "5", 1, 3, noise_hz=0.0)
    b, _ = render_robot(replace(rob, geometry=replace(rob.geometry, tread_seeds=(1, 2, 3, 4, 5, 6))), "5", 1, 3,
                        noise_hz=0.0)
    c, _ = render_robot(replace(rob, geometry=replace(rob.geometry, tread_seeds=(1, 2, 3, 4, 99, 6))), "5", 1, 3,
                        noise_hz=0.0)
    assert np.array_equal(a.events, b.events)                   # the default robot's seeds: today's recording
    assert not np.array_equal(a.events, c.events)               # leg 5 moves: its new tread shows


@pytest.mark.parametrize("v", [[1, 2, 3], [1, 2, 3, 4, 5, -1], [1, 2, 3, 4, 5, 6.5], "abc"])
def test_bad_tread_seeds_are_user_errors(v):
    with pytest.raises(UserError, match="tread_seeds"):
        robot_from_dict({"legs": {"tread_seeds": v}})
