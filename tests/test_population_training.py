"""Training inside Lava on the population (benchmarks/test_bench_population_training.py), in small:
the verdicts on crafted rows (a weight, loop or score difference fails the target it should), the
summary's bars, and one random robot end to end (seed 8, the population's first DAVIS346 robot,
chosen for speed) trained in lava and lava-fixed from its events and run on its tripod."""
import numpy as np

from neuromap.workflows.population_training import COLUMNS, meets, run_training_robot, summarise


def _row(backend, **kw):
    row = {"seed": 0, "backend": backend, "target": "same_scores" if backend == "lava-fixed" else "identical",
           "error": "", "same_loops": True, "w_identical": True, "same_gait_scores": True, "w_max_abs_diff": 0.0}
    row.update(kw)
    return row


def test_the_verdicts_on_crafted_rows():
    assert meets(_row("lava")) and meets(_row("lava-fixed", w_identical=False, w_max_abs_diff=0.2))
    assert not meets(_row("lava", w_identical=False))             # float: the weights must be numpy's
    assert not meets(_row("lava", same_loops=False))
    assert not meets(_row("lava-fixed", same_gait_scores=False))
    assert not meets(_row("lava-fixed", error="LavaRunError: boom"))
    rows = [dict(_row("lava"), seed=s, meets_target=True) for s in range(20)]
    rows += [dict(_row("lava-fixed", same_gait_scores=s != 3), seed=s) for s in range(20)]
    robots = [{"seed": s, "failure": "", "lava_meets": True, "lava-fixed_meets": s != 3} for s in range(20)]
    robots.append({"seed": 20, "failure": "refused: too few movements"})
    summ = summarise(robots, rows)
    assert summ["compared_robots"] == 20 and summ["refused"] == [20]
    assert summ["backends"]["lava"]["verdict"] == "holds" and summ["backends"]["lava"]["robots_meeting"] == 20
    f = summ["backends"]["lava-fixed"]
    assert f["robots_meeting"] == 19 and f["fraction"] == 0.95 and f["verdict"] == "holds"
    assert f["robots_failing"] == [3] and f["same_gait_scores"] == 19
    robots[4]["lava_meets"] = False                               # one float robot off: "identical" is refuted
    assert summarise(robots, rows)["backends"]["lava"]["verdict"] == "FAILS"


def test_one_random_robot_trained_in_lava_end_to_end():
    res = run_training_robot(8, gaits=("tripod",))
    assert res["robot"]["failure"] == ""
    by = {r["backend"]: r for r in res["runs"]}
    assert set(by) == {"lava", "lava-fixed"} and set(COLUMNS) >= set(by["lava"])
    lava, fixed = by["lava"], by["lava-fixed"]
    assert lava["error"] == "" and fixed["error"] == ""
    assert lava["w_identical"] and lava["w_max_abs_diff"] == 0.0 and lava["same_loops"]
    assert fixed["loops"] == fixed["numpy_loops"] and not fixed["w_identical"]
    assert 0 < fixed["w_max_abs_diff"] < 0.1 * fixed["w_scale"]
    for r in (lava, fixed):
        assert r["tripod_hits"] == r["tripod_numpy_hits"] == r["tripod_movements"] > 0
        assert r["tripod_false"] == r["tripod_numpy_false"] and r["meets_target"]
    assert res["robot"]["lava_meets"] and res["robot"]["lava-fixed_meets"]
    assert np.isfinite(res["robot"]["cpu_s"])


def test_the_report_shows_the_lava_training_table(tmp_path):
    import json

    from neuromap.report.page import Report
    from neuromap.report.population_fidelity import TRAINING, add_training_section

    summ = summarise([{"seed": 0, "failure": "", "lava_meets": True, "lava-fixed_meets": False}],
                     [_row("lava", meets_target=True), _row("lava-fixed", same_loops=False, w_identical=False,
                                                            w_max_abs_diff=0.3)])
    summ.update(complete=True, planned=1, seeds_done=[0], wall_s=2.0, workers=1)
    rep = Report("t", tmp_path)
    add_training_section(rep, [tmp_path])
    assert not [b for b in rep.blocks if b[0] == "t"]                 # not run: a sentence, no table
    (tmp_path / TRAINING).write_text(json.dumps(summ))
    add_training_section(rep, [tmp_path / "nothing", tmp_path])
    t = {b[1]: b[2] for b in rep.blocks if b[0] == "t"}["population_lava_training"]
    assert t[["backend", "robots meeting it", "verdict", "same loops"]].values.tolist() == [
        ["lava", "1/1", "holds", 1], ["lava-fixed", "0/1", "FAILS", 0]]
    assert t["largest weight difference"].tolist() == [0.0, 0.3]
    rep.discard()
