"""``neuromap animate``: a GIF (Pillow) and an MP4 (ffmpeg) of a run directory, frame by frame in
time with the run; without ffmpeg an .mp4 is one clear ``error:`` line and a GIF still works."""
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from neuromap.cli import main


@pytest.fixture(scope="module")
def run_dir(tripod_run):
    """The session's imitate run of the re-cut tripod (conftest.py); animate only reads it."""
    return tripod_run


def _cli(capsys, *args):
    """``neuromap ARGS`` in this process: (exit code, stderr lines)."""
    capsys.readouterr()
    rc = main([str(a) for a in args])
    return rc, capsys.readouterr().err.strip().splitlines()


def test_gif_has_one_frame_per_step_and_moves(run_dir, tmp_path):
    out = tmp_path / "tripod.gif"
    poster = tmp_path / "poster.png"
    assert main(["animate", str(run_dir), "--out", str(out), "--duration", "1.2", "--step", "2", "--dpi", "30",
                 "--poster", str(poster)]) == 0
    im = Image.open(out)
    assert im.format == "GIF" and im.n_frames == 15           # 1.2 s / 40 ms = 30 steps, every 2nd
    assert im.info["duration"] == 80                           # real time: 2 x 40 ms per frame
    frames = []
    for k in range(im.n_frames):
        im.seek(k)
        frames.append(np.asarray(im.convert("L"), dtype=np.int16))
    assert im.size == (330, 90)
    diffs = [np.abs(frames[k + 1] - frames[k]).sum() for k in range(len(frames) - 1)]
    assert min(diffs) > 0                                      # every frame differs: the clock and traces advance
    assert Image.open(poster).size == im.size
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_the_student_legs_follow_student_csv(run_dir):
    from neuromap.report.animate import _leg_lines, load_run

    run = load_run(run_dir)
    j = int(np.argmax(run.lift[:, 0]))                         # leg 1 at its highest lift
    seg, lifted = _leg_lines(run.hip[j], run.lift[j])
    rest, _ = _leg_lines(np.zeros(6), np.zeros(6))
    assert lifted[0] and np.linalg.norm(seg[0, 1] - seg[0, 0]) < np.linalg.norm(rest[0, 1] - rest[0, 0])
    assert run.roi_frames.shape == (len(run.v), 120, 120) and run.roi_frames.any()
    # the run directory's display copy equals the ROI frames framed again from the recording
    from neuromap.report.animate import roi_preview
    import json

    s = json.loads((run_dir / "summary.json").read_text())
    assert (run_dir / "roi_frames.npz").stat().st_size < 40_000 * len(run.v) * run.dt   # < 40 kB per second
    assert np.array_equal(run.roi_frames, roi_preview(s["recording"], s["roi"], s["dt"], len(run.v), 5))
    assert run.i10.shape == (len(run.v), 60, 60) and run.spikes.sum() > 0


def test_mp4_with_ffmpeg(run_dir, tmp_path, capsys):
    assert shutil.which("ffmpeg"), "ffmpeg is not installed (scripts/setup.sh installs Debian's ffmpeg)"
    out = tmp_path / "tripod.mp4"
    rc, err = _cli(capsys, "animate", run_dir, "--out", out, "--duration", "0.8", "--dpi", "30")
    assert rc == 0, err
    assert out.read_bytes()[4:8] == b"ftyp" and "20 frames at 25 fps" in err[-1]


def test_without_ffmpeg_mp4_is_a_clear_error_and_gif_still_works(run_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "nobin"))
    rc, err = _cli(capsys, "animate", run_dir, "--out", tmp_path / "a.mp4", "--duration", "0.4")
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("error: writing .mp4 needs ffmpeg") and "apt-get install ffmpeg" in err[0]
    assert not list(tmp_path.glob("*.mp4")) and not list(tmp_path.glob(".*"))
    rc, err = _cli(capsys, "animate", run_dir, "--out", tmp_path / "a.gif", "--duration", "0.4", "--dpi", "20")
    assert rc == 0, err
    assert Image.open(tmp_path / "a.gif").n_frames == 10


@pytest.mark.parametrize("args, fragment", [
    (["{missing}", "--out", "{tmp}/a.gif"], "run directory not found"),
    (["{empty}", "--out", "{tmp}/a.gif"], "not a run directory"),
    (["{run}", "--out", "{tmp}/a.avi"], "must be a .gif or an .mp4"),
    (["{run}", "--out", "{tmp}/a.gif", "--start", "999"], "lie outside the run"),
    (["{run}", "--out", "{tmp}/a.gif", "--step", "0"], "--step must be >= 1"),
])
def test_bad_input(run_dir, tmp_path, args, fragment, capsys):
    (tmp_path / "empty").mkdir()
    fill = dict(missing=tmp_path / "nope", empty=tmp_path / "empty", run=run_dir, tmp=tmp_path)
    rc, err = _cli(capsys, "animate", *[a.format(**fill) for a in args])
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("error:") and fragment in err[0], err
    assert not [p for p in tmp_path.iterdir() if p.suffix in (".gif", ".avi") or p.name.startswith(".")]


def test_help():
    res = subprocess.run([sys.executable, "-m", "neuromap", "animate", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "--out" in res.stdout and ".mp4" in res.stdout


@pytest.mark.parametrize("row", ["abc,0.0,1", "1e30029571461243,0.0,1", "3,0.12,x"])
def test_damaged_spikes_csv_is_one_error_line(run_dir, tmp_path, capsys, row):
    """A run directory whose spikes.csv holds text where a step or a neuron number belongs (one
    with an exponent pandas' own parser crashes on, too): one error line, exit 2, nothing written."""
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    (d / "spikes.csv").write_text(f"step,time_s,neuron\n{row}\n")
    rc, err = _cli(capsys, "animate", d, "--out", tmp_path / "a.gif")
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("error:") and "spikes.csv" in err[0], err
    assert not (tmp_path / "a.gif").exists()
