"""Watch the student imitate: an animation of one run directory (``neuromap animate``).

Frame k (one per SNN step of the run's dt, ``t = k * dt``) shows side by side:

1. the expert's event frame k inside the region of interest (polarities merged; OR-pooled for
   display, :func:`neuromap.preprocess.preview_pool`: the default 600x600 -> 120x120;
   ``roi_frames.npz``),
2. the I10 image (the SNN's input spikes of step k, from ``input_spikes.npz``: the ROI after the
   run's b x b Andpool, 60x60 for the default 10x10),

The panels' titles give the run's own frame length and Andpool block (``summary.json`` ``dt`` and
``and_block``: :func:`panel_titles`), not the default model's.
3. the six neurons' membrane potentials up to t (``traces.npz``, each scaled so rest is 0 and
   threshold 1, stacked one above the other) with their output spikes (``spikes.csv``) as dots,
4. the student hexapod from above at t (``student.csv``): body, and each leg drawn at its hip
   angle, foreshortened by its lift (cos of the lift angle) with an open foot while lifted.

The ROI event frames come from ``roi_frames.npz`` in the run directory when it has one, otherwise
they are framed again from the run's recording (``summary.json``'s ``recording`` and ``roi``).
GIFs are written with Pillow, MP4 with ffmpeg (a missing ffmpeg is a :class:`UserError` that says
so; GIF needs nothing extra).
"""
from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuromap.csv_io import read_csv
from neuromap.rundir import load_spikes
from neuromap.config import window_us
from neuromap.errors import UserError

#: legs from above, robot heading +x (image y up here): hip position (x, y) on a 2.5 x 1.5 body
#: and the rest angle of the leg (deg); legs 1-3 left front-to-rear, 4-6 right rear-to-front
#: (neuromap.events.synth.hexapod's numbering; tripods {1,3,5} | {2,4,6})
HIPS = ((0.9, 0.75, 60.0), (0.0, 0.75, 90.0), (-0.9, 0.75, 120.0),
        (-0.9, -0.75, -120.0), (0.0, -0.75, -90.0), (0.9, -0.75, -60.0))
LEG_LEN = 1.3


@dataclass
class RunData:
    dt: float
    i10: np.ndarray          # (T, 60, 60) bool
    v: np.ndarray            # (T, 6) V
    spikes: np.ndarray       # (T, 6) bool
    student_t: np.ndarray    # (S,) s
    hip: np.ndarray          # (S, 6) rad
    lift: np.ndarray         # (S, 6) rad
    roi_frames: np.ndarray   # (T, h, w) bool, display-pooled
    v_rest: float
    v_thresh: float
    title: str
    and_block: int           # b of the run's b x b Andpool (summary.json)


def load_run(run_dir) -> RunData:
    """Everything the animation needs from a run directory, checked (a UserError names what lacks)."""
    d = Path(run_dir)
    if not d.is_dir():
        raise UserError(f"{d}: run directory not found")
    need = ("summary.json", "input_spikes.npz", "traces.npz", "spikes.csv", "student.csv")
    missing = [n for n in need if not (d / n).is_file()]
    if missing:
        raise UserError(f"{d}: not a run directory of 'neuromap imitate' (lacks {', '.join(missing)})")
    try:
        s = json.loads((d / "summary.json").read_text())
        dt = float(s["dt"])
        with np.load(d / "input_spikes.npz") as z:
            flat = np.asarray(z["s"], dtype=bool)
        with np.load(d / "traces.npz") as z:
            v = np.asarray(z["v"], dtype=float)
        st = read_csv(d / "student.csv")
    except (KeyError, ValueError, OSError) as exc:
        raise UserError(f"{d}: unreadable run directory ({type(exc).__name__}: {exc})") from None
    T, n_in = flat.shape
    side = int(round(np.sqrt(n_in)))
    if side * side != n_in or v.shape[0] != T or v.shape[1] != 6:
        raise UserError(f"{d}: input_spikes.npz ({flat.shape}) and traces.npz ({v.shape}) do not match")
    spikes = load_spikes(d / "spikes.csv", T, 6)     # (checked: integers, steps and neurons in range)
    hips = [f"hip_{k}" for k in range(1, 7)]
    lifts = [f"lift_{k}" for k in range(1, 7)]
    if not set(["time_s", *hips, *lifts]) <= set(st.columns):
        raise UserError(f"{d / 'student.csv'}: needs columns time_s, hip_1..hip_6, lift_1..lift_6")
    from neuromap.config import load_model

    v_rest, v_thresh = -0.065, -0.052
    model = Path(s.get("model", ""))
    if (model / "model.toml").is_file():
        cfg = load_model(model)
        v_rest, v_thresh = cfg.v_rest, cfg.v_thresh
    roi_frames = _roi_frames(d, s, T)
    title = f"{s.get('gait_name') or Path(s.get('recording', d)).stem} [{s.get('backend', '?')}]"
    try:   # the run's Andpool block; a directory without it: the ROI's width over I10's
        and_block = int(s["and_block"]) if "and_block" in s else int(s["roi"][2]) // side
    except (KeyError, IndexError, TypeError, ValueError):
        raise UserError(f"{d / 'summary.json'}: needs the run's Andpool block 'and_block' or its 'roi'") from None
    return RunData(dt, flat.reshape(T, side, side), v, spikes, st["time_s"].to_numpy(), st[hips].to_numpy(),
                   st[lifts].to_numpy(), roi_frames, v_rest, v_thresh, title, and_block)


def panel_titles(run: RunData) -> tuple[str, str]:
    """Titles of the event-frame and I10 panels, with the run's frame length and Andpool block."""
    b, (h, w) = run.and_block, run.i10.shape[1:]
    return (f"expert: events in ROI ({run.dt * 1e3:g} ms)", f"I10 ({b}x{b} Andpool -> {w}x{h}, SNN input)")


def roi_preview(recording, roi, dt: float, n: int, pool: int) -> np.ndarray:
    """(n, h/pool, w/pool) bool: the ``dt`` s event frames of ``recording`` inside ``roi`` (x, y, w, h),
    OR-pooled by ``pool`` (streamed; memory bounded by one block of frames)."""
    from neuromap.events.io import open_stream
    from neuromap.frames.binning import FrameStream

    win = window_us(dt)
    with open_stream(recording) as st:
        fs = FrameStream(st.sensor_size, win, tuple(int(a) for a in roi), num_frames=n, pool=pool, pool_op="or")
        blocks = [f for chunk in st for _, f in fs.push(chunk)]
        blocks += [f for _, f in fs.finish()]
    x = np.concatenate(blocks) if blocks else np.zeros((0, roi[3] // pool, roi[2] // pool), bool)
    if len(x) < n:
        x = np.concatenate([x, np.zeros((n - len(x),) + x.shape[1:], bool)])
    return x[:n]


def _roi_frames(d: Path, s: dict, T: int) -> np.ndarray:
    from neuromap.preprocess import preview_pool

    if (d / "roi_frames.npz").is_file():
        try:
            with np.load(d / "roi_frames.npz") as z:
                x = np.unpackbits(z["bits"], axis=-1, count=int(z["width"])).astype(bool)
        except (KeyError, ValueError, OSError) as exc:
            raise UserError(f"{d / 'roi_frames.npz'}: unreadable ({type(exc).__name__}: {exc})") from None
        if len(x) != T:
            raise UserError(f"{d / 'roi_frames.npz'}: {len(x)} frames, the run has {T}")
        return x
    rec = s.get("recording")  # run directories written before roi_frames.npz existed
    if not rec or not Path(rec).is_file():
        raise UserError(f"{d}: has no roi_frames.npz and its recording {rec} is gone (needed for the event frames)")
    return roi_preview(rec, s["roi"], float(s["dt"]), T, preview_pool(int(s.get("and_block", 10))))


def _leg_lines(hip_t: np.ndarray, lift_t: np.ndarray):
    """(6, 2, 2) leg segments (hip -> foot) from above, and (6,) bool lifted."""
    seg = np.zeros((6, 2, 2))
    for k, (x, y, rest) in enumerate(HIPS):
        # hip swing moves the foot forward (+x): left legs turn clockwise, right legs anticlockwise
        ang = np.deg2rad(rest) + (-hip_t[k] if y > 0 else hip_t[k])
        L = LEG_LEN * np.cos(lift_t[k])
        seg[k] = [(x, y), (x + L * np.cos(ang), y + L * np.sin(ang))]
    return seg, lift_t > 1e-6


def render(run: RunData, out, *, start_s: float = 0.0, duration_s: float | None = None, step: int = 1,
           fps: float | None = None, dpi: int = 60, poster=None) -> dict:
    """Write the animation of ``run`` to ``out`` (.gif or .mp4), frames ``start_s`` .. ``start_s +
    duration_s`` every ``step``-th SNN step, played at ``fps`` (default: real time). ``poster``: also
    write a PNG of the shown frame with the most lit I10 pixels there. Returns {frames, fps, bytes}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    from neuromap.report.figures import LEG_COLORS
    from neuromap.atomic import atomic_path

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise UserError(f"--out {out}: the animation must be a .gif or an .mp4 file")
    if step < 1 or dpi < 10:
        raise UserError("--step must be >= 1 and --dpi >= 10")
    if suffix == ".mp4" and not shutil.which(matplotlib.rcParams["animation.ffmpeg_path"]):
        raise UserError("writing .mp4 needs ffmpeg, which is not installed (Debian: apt-get install ffmpeg); "
                        "a .gif needs nothing extra")
    T = len(run.v)
    k0 = int(round(start_s / run.dt))
    k1 = T if duration_s is None else min(T, k0 + int(round(duration_s / run.dt)))
    if not 0 <= k0 < T or k1 <= k0:
        raise UserError(f"--start {start_s} s / --duration {duration_s} s lie outside the run's "
                        f"{T * run.dt:.2f} s")
    ks = np.arange(k0, k1, step)
    fps = fps or 1.0 / (run.dt * step)
    if fps <= 0:
        raise UserError("--fps must be positive")
    t = np.arange(T) * run.dt

    fig = plt.figure(figsize=(11, 3.0))
    gs = fig.add_gridspec(1, 4, width_ratios=[1, 1, 1.6, 1.1], wspace=0.18, left=0.01, right=0.99, bottom=0.14,
                          top=0.84)
    ax_ev, ax_i10, ax_v, ax_bot = (fig.add_subplot(gs[0, i]) for i in range(4))
    im_ev = ax_ev.imshow(run.roi_frames[k0], cmap="gray_r", vmin=0, vmax=1, interpolation="nearest")
    t_ev, t_i10 = panel_titles(run)
    ax_ev.set_title(t_ev, fontsize=8)
    im_i10 = ax_i10.imshow(run.i10[k0], cmap="Reds", vmin=0, vmax=1, interpolation="nearest")
    ax_i10.set_title(t_i10, fontsize=8)
    for ax in (ax_ev, ax_i10):
        ax.set_xticks([])
        ax.set_yticks([])
    scale = (run.v - run.v_rest) / (run.v_thresh - run.v_rest)
    lines, dots = [], []
    for n in range(6):
        off = 5 - n
        ax_v.axhline(off + 1, color="0.85", lw=0.5)
        lines.append(ax_v.plot([], [], color=LEG_COLORS[n], lw=1)[0])
        dots.append(ax_v.plot([], [], "o", color=LEG_COLORS[n], ms=4)[0])
    ax_v.set_xlim(t[k0], t[k1 - 1] + run.dt)
    ax_v.set_ylim(-0.2, 6.4)
    ax_v.set_yticks([5 - n + 0.5 for n in range(6)])
    ax_v.set_yticklabels([f"n{n + 1}" for n in range(6)], fontsize=7)
    ax_v.tick_params(axis="x", labelsize=7)
    ax_v.set_xlabel("time (s)", fontsize=7)
    ax_v.set_title("membrane V (rest 0 - threshold 1) and spikes", fontsize=8)
    ax_bot.add_patch(plt.Rectangle((-1.25, -0.75), 2.5, 1.5, color="0.6"))
    ax_bot.annotate("", xy=(1.6, 0), xytext=(0.9, 0), arrowprops=dict(arrowstyle="->", color="0.3"))
    legs = [ax_bot.plot([], [], "-", color=LEG_COLORS[n], lw=3, solid_capstyle="round")[0] for n in range(6)]
    feet = [ax_bot.plot([], [], "o", color=LEG_COLORS[n], ms=6)[0] for n in range(6)]
    ax_bot.set_xlim(-2.6, 2.6)
    ax_bot.set_ylim(-2.4, 2.4)
    ax_bot.set_aspect("equal")
    ax_bot.set_xticks([])
    ax_bot.set_yticks([])
    title = ax_bot.set_title("", fontsize=8)
    fig.suptitle(f"neuromap: student imitating {run.title}", fontsize=9)

    def draw(k):
        im_ev.set_data(run.roi_frames[k])
        im_i10.set_data(run.i10[k])
        for n in range(6):
            lines[n].set_data(t[k0:k + 1], 5 - n + np.clip(scale[k0:k + 1, n], -0.2, 1.2))
            sk = np.flatnonzero(run.spikes[k0:k + 1, n]) + k0
            dots[n].set_data(t[sk], np.full(len(sk), 5 - n + 1.05))
        j = min(len(run.student_t) - 1, int(np.searchsorted(run.student_t, t[k] - 1e-9)))
        seg, lifted = _leg_lines(run.hip[j], run.lift[j])
        for n in range(6):
            legs[n].set_data(seg[n, :, 0], seg[n, :, 1])
            feet[n].set_data([seg[n, 1, 0]], [seg[n, 1, 1]])
            feet[n].set_markerfacecolor("white" if lifted[n] else LEG_COLORS[n])
        title.set_text(f"student from above, t = {t[k]:.2f} s")
        return []

    if poster is not None:  # the shown frame where the SNN sees the most: a leg moving
        draw(ks[int(np.argmax(run.i10[ks].reshape(len(ks), -1).sum(axis=1)))])
        with atomic_path(poster) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
            tmp.chmod(0o644)
    anim = animation.FuncAnimation(fig, draw, frames=ks, blit=False)
    writer = (animation.PillowWriter(fps=fps) if suffix == ".gif"
              else animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p", "-vf", "scale=trunc(iw/2)*2:trunc(ih/2)*2"]))
    with atomic_path(out) as tmp:
        anim.save(str(tmp), writer=writer, dpi=dpi)
        tmp.chmod(0o644)
    plt.close(fig)
    return {"frames": int(len(ks)), "fps": float(fps), "bytes": out.stat().st_size}
