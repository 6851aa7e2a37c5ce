"""neuromap.frames.roi: --roi parsing and checks, and the automatic window on synthetic scenes."""
from __future__ import annotations

import numpy as np
import pytest

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE
from neuromap.frames.binning import bin_events
from neuromap.frames.roi import activity_map, auto_roi, check_roi, parse_roi

SENSOR = (320, 200)
WIN = 1000  # us per frame in these scenes


def scene(centre, *, n_frames=120, radius=22, noise_per_frame=60, hot=(), hot_rate=30, extra=None, seed=0):
    """Six 'legs' (small blobs) jittering on a circle around ``centre``, one or two moving per
    frame, plus uniform background noise (``noise_per_frame`` events per frame over the whole
    sensor) and hot pixels firing ``hot_rate`` times every frame."""
    rng = np.random.default_rng(seed)
    W, H = SENSOR
    t, x, y = [], [], []
    cx, cy = centre

    def add(k, n, px, py):
        t.append(rng.integers(k * WIN, (k + 1) * WIN, n))
        x.append(np.clip(np.round(px), 0, W - 1))
        y.append(np.clip(np.round(py), 0, H - 1))

    for k in range(n_frames):
        for leg in rng.choice(6, size=rng.integers(1, 3), replace=False):
            a = leg * np.pi / 3 + rng.normal(0, 0.1)
            lx, ly = cx + radius * np.cos(a), cy + radius * np.sin(a)
            add(k, 40, lx + rng.normal(0, 3, 40), ly + rng.normal(0, 3, 40))
        if extra is not None:  # a weaker moving thing elsewhere
            add(k, 8, extra[0] + rng.normal(0, 3, 8), extra[1] + rng.normal(0, 3, 8))
        n = rng.poisson(noise_per_frame)
        add(k, n, rng.integers(0, W, n), rng.integers(0, H, n))
        for hx, hy in hot:
            add(k, hot_rate, np.full(hot_rate, hx), np.full(hot_rate, hy))
    ev = np.zeros(sum(map(len, t)), dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"] = np.concatenate(t), np.concatenate(x), np.concatenate(y)
    return ev[np.argsort(ev["t"], kind="stable")]


def centre_of(roi):
    x, y, w, h = roi
    return x + w / 2, y + h / 2


# ---------------------------------------------------------------------------------- parsing
def test_parse_roi_ok():
    assert parse_roi("auto", SENSOR, 10) == "auto"
    assert parse_roi("  AUTO ", SENSOR, 10) == "auto"
    assert parse_roi("10,20,100,50", SENSOR, 10) == (10, 20, 100, 50)
    assert parse_roi(" 0, 0 ,320, 200", SENSOR, 10) == (0, 0, 320, 200)
    assert parse_roi((1, 2, 30, 40), SENSOR, 10) == (1, 2, 30, 40)


@pytest.mark.parametrize("text, msg", [
    ("", "X,Y,W,H"),
    ("10,20,100", "X,Y,W,H"),
    ("10,20,100,50,3", "X,Y,W,H"),
    ("a,b,c,d", "X,Y,W,H"),
    ("1.5,2,100,50", "X,Y,W,H"),
    ("0,0,330,200", "outside"),
    ("300,0,30,10", "outside"),
    ("-10,0,100,50", "outside"),
    ("0,0,0,50", "positive"),
    ("0,0,105,50", "multiple"),
    ("0,0,100,55", "multiple"),
])
def test_parse_roi_errors(text, msg):
    with pytest.raises(UserError, match=msg) as e:
        parse_roi(text, SENSOR, 10)
    assert str(e.value).startswith("--roi") and "\n" not in str(e.value)


def test_check_roi():
    assert check_roi((0, 0, 7, 3), SENSOR) == (0, 0, 7, 3)
    assert check_roi(np.array([5, 5, 10, 10]), SENSOR, 5) == (5, 5, 10, 10)
    for bad in [(0, 0, 7), (0, 0, 2.5, 3), ("a", 0, 1, 1), 5, (True, 0, 1, 1)]:
        with pytest.raises(UserError):
            check_roi(bad, SENSOR)


# ---------------------------------------------------------------------------------- auto ROI
def test_activity_map_counts_frames_not_events():
    ev = np.zeros(5, dtype=EVENT_DTYPE)
    ev["t"] = [0, 1, 2, 1500, 2500]   # pixel (3, 1): three events in frame 0, one each in 1 and 2
    ev["x"], ev["y"] = 3, 1
    a = activity_map(ev, (5, 4), 1000)
    assert a.shape == (4, 5) and a[1, 3] == 3 and a.sum() == 3
    f = bin_events(ev, (5, 4), 1000)
    np.testing.assert_array_equal(activity_map(f, (5, 4)), a)


@pytest.mark.parametrize("centre", [(160, 100), (90, 70), (241, 133)])
def test_auto_roi_finds_the_robot_despite_noise_and_hot_pixels(centre):
    hot = [(5, 5), (300, 190), (250, 20), (20, 180), (150, 10)]
    ev = scene(centre, hot=hot, noise_per_frame=80, seed=centre[0])
    roi = auto_roi(ev, SENSOR, size=100, block=10, window_us=WIN)
    assert roi[2:] == (100, 100)
    cx, cy = centre_of(roi)
    assert abs(cx - centre[0]) <= 4 and abs(cy - centre[1]) <= 4, (roi, centre)
    # the same from a full-sensor frame stack
    f = bin_events(ev, SENSOR, WIN)
    assert auto_roi(f, SENSOR, size=100, block=10) == roi


def test_auto_roi_under_heavy_background_noise():
    # noise lights ~20% of all pixels in every frame (5 Hz per pixel at 40 ms frames), plus hot pixels
    W, H = SENSOR
    ev = scene((200, 90), n_frames=60, noise_per_frame=int(0.22 * W * H), hot=[(10, 10), (190, 150)], seed=7)
    lit = bin_events(ev, SENSOR, WIN).mean()
    assert lit > 0.19
    cx, cy = centre_of(auto_roi(ev, SENSOR, size=100, block=10, window_us=WIN))
    assert abs(cx - 200) <= 5 and abs(cy - 90) <= 5


def test_auto_roi_ignores_weaker_distant_motion():
    ev = scene((220, 110), extra=(40, 40), noise_per_frame=40)
    cx, cy = centre_of(auto_roi(ev, SENSOR, size=100, block=10, window_us=WIN))
    assert abs(cx - 220) <= 4 and abs(cy - 110) <= 4


def test_auto_roi_clamps_inside_the_sensor():
    ev = scene((20, 185), radius=12)
    x, y, w, h = auto_roi(ev, SENSOR, size=100, block=10, window_us=WIN)
    assert (x, y + h) == (0, 200) and (w, h) == (100, 100)


def test_auto_roi_without_activity():
    empty = np.zeros(0, dtype=EVENT_DTYPE)
    assert auto_roi(empty, SENSOR, size=100, block=10) == (110, 50, 100, 100)
    assert auto_roi(np.zeros((3, 200, 320), bool), SENSOR, size=100, block=10) == (110, 50, 100, 100)
    rng = np.random.default_rng(5)
    ev = np.zeros(3000, dtype=EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 30 * WIN, 3000))
    ev["x"], ev["y"] = rng.integers(0, 320, 3000), rng.integers(0, 200, 3000)
    x, y, w, h = auto_roi(ev, SENSOR, size=100, block=10, window_us=WIN)
    assert 0 <= x <= 220 and 0 <= y <= 100 and (w, h) == (100, 100)


def test_auto_roi_sensor_too_small():
    ev = scene((100, 100))
    with pytest.raises(UserError, match="smaller than the 600x600"):
        auto_roi(ev, SENSOR, size=600, block=10)
    x, y, w, h = auto_roi(ev, SENSOR, size=600, block=10, shrink=True, window_us=WIN)
    assert (x, y, w, h) == (0, 0, 320, 200)
    x, y, w, h = auto_roi(ev, (345, 260), size=300, block=10, shrink=True, window_us=WIN)
    assert (w, h) == (300, 260) and y == 0
    with pytest.raises(UserError, match="multiple"):
        auto_roi(ev, SENSOR, size=105, block=10)
