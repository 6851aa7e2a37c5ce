"""Leg estimator (Algorithm 2) and the prior fit on hand-made images."""
import numpy as np
import pytest
from hypothesis import given, strategies as st

from neuromap.errors import UserError
from neuromap.task.legs import Priors, body_history, centroid, fit_priors, leg_angles, movement_runs, wrap


@given(st.floats(-50, 50, allow_nan=False))
def test_wrap_range_and_equivalence(a):
    w = float(wrap(a))
    assert -np.pi <= w < np.pi
    assert abs(np.exp(1j * w) - np.exp(1j * a)) < 1e-9


def test_body_history_is_or_of_the_last_frames():
    b = np.zeros((6, 2, 2), dtype=bool)
    b[1, 0, 0] = True
    h = body_history(b, 2)
    assert h[1:4, 0, 0].all() and not h[0, 0, 0] and not h[4, 0, 0]


def test_theta_points_from_leg_to_body():
    T = 3
    i10 = np.zeros((T, 60, 60), dtype=bool)
    body = np.zeros((T, 60, 60), dtype=bool)
    body[:, 25:35, 25:35] = True      # body centred at (29.5, 29.5)
    i10[2, 10, 50] = True             # a leg up-right of the body (x=50, y=10)
    th = leg_angles(i10, body, 10)
    assert np.isnan(th[:2]).all()
    assert th[2] == pytest.approx(np.arctan2(29.5 - 10, 29.5 - 50))


def test_mask_removes_the_leg_from_the_body():
    i10 = np.zeros((1, 8, 8), dtype=bool)
    body = np.zeros((1, 8, 8), dtype=bool)
    body[0, 0, 0] = body[0, 7, 7] = True
    i10[0, 7, 7] = True
    th = leg_angles(i10, body, 0)
    assert th[0] == pytest.approx(np.arctan2(0 - 7, 0 - 7))  # body centroid is (0,0) alone


def test_classify_wraps_around_pi():
    pri = Priors(np.array([3.1, 1.57, 0.0, -1.57, -2.5, 2.0]), np.full(6, 0.3))
    assert pri.classify([-3.13])[0] == 1   # -3.13 is 0.05 rad from 3.1 across the wrap
    assert pri.classify([np.nan])[0] == 0


def test_movement_runs_joins_short_gaps():
    a = np.array([0, 1, 1, 0, 1, 0, 0, 0, 1], dtype=bool)
    assert movement_runs(a, 1) == [(1, 4), (8, 8)]


def test_fit_priors_recovers_leg_angles_in_training_order():
    rng = np.random.default_rng(0)
    true = wrap(np.array([2.4, 1.6, 0.8, -0.8, -1.6, -2.4]) + 0.7)  # a rotated robot
    theta, active = [], []
    for loop in range(2):
        for leg in range(6):
            theta += list(true[leg] + rng.normal(0, 0.05, 8)) + [np.nan] * 20
            active += [True] * 8 + [False] * 20
    pri, legs = fit_priors(np.array(theta), np.array(active), 0.04)
    assert legs[:8].tolist() == [1] * 8 and set(legs[28:36]) == {2}
    np.testing.assert_allclose(wrap(pri.means - true), 0, atol=0.05)
    assert (pri.widths < 0.1).all()


def test_fit_priors_by_angle_when_movements_are_not_separated_in_time():
    rng = np.random.default_rng(1)
    true = np.array([2.4, 1.6, 0.8, -0.8, -1.6, -2.4])
    theta = np.concatenate([true[leg] + rng.normal(0, 0.05, 8) for leg in range(6)] + [true[:3]])
    pri, legs = fit_priors(theta, np.ones(theta.size, bool), 0.04)   # one run: no pauses
    np.testing.assert_allclose(pri.means, true, atol=0.05)
    assert legs[-3:].tolist() == [1, 2, 3]


def test_fit_priors_refuses_legs_it_cannot_separate():
    theta = np.linspace(-3, 3, 121)         # angles spread evenly, no pauses: no clusters
    with pytest.raises(UserError, match="not separated"):
        fit_priors(theta, np.ones(121, bool), 0.04)
    with pytest.raises(UserError, match="only 2 frames"):
        fit_priors(np.r_[0.0, 1.0, np.nan], np.ones(3, bool), 0.04)


def test_centroid_empty():
    assert centroid(np.zeros((3, 3), bool)) is None


def test_vote_labels_gives_each_movement_its_majority_leg():
    from neuromap.task.legs import vote_labels

    labels = np.array([0, 5, 5, 6, 5, 0, 0, 0, 0, 2, 2, 0], dtype=np.int8)
    assert vote_labels(labels, 2).tolist() == [0, 5, 5, 5, 5, 0, 0, 0, 0, 2, 2, 0]
