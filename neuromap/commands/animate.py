"""``neuromap animate RUN_DIR --out RUN.gif|RUN.mp4``: watch the student imitate.

Frame by frame, side by side: the expert's event frame (one per SNN step of the run's dt) in the
region of interest, the I10 image the SNN sees, the six neurons' membrane potentials and spikes, and the student hexapod from
above moving its legs (student.csv). GIF needs nothing extra (Pillow); MP4 needs ffmpeg.
"""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("animate", help="animation of a run: event frames, I10, membrane traces, student hexapod",
                       description=__doc__)
    p.add_argument("run_dir", help="run directory (from 'neuromap imitate')")
    p.add_argument("--out", required=True, help="animation file to write: .gif (Pillow) or .mp4 (ffmpeg)")
    p.add_argument("--start", type=float, default=None, help="first frame, seconds into the run (default 0)")
    p.add_argument("--duration", type=float, default=None, help="seconds to show (default: to the end)")
    p.add_argument("--step", type=int, default=1,
                   help="show every STEP-th frame (one per SNN step of the run's dt; default 1)")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default: real time)")
    p.add_argument("--dpi", type=int, default=60, help="resolution (dots per inch of an 11x3 inch figure; default 60: 660x180 pixels)")
    p.add_argument("--poster", default=None, help="also write a still (the shown frame with the most lit I10 pixels) as a PNG here")
    p.set_defaults(func=run)


def _window(args, T: int, dt: float) -> None:
    """Refuse a --start / --duration that shows no frame of a run of ``T`` frames of ``dt`` s,
    naming only the options given."""
    from neuromap.errors import UserError

    span = f"the run's {T * dt:.2f} s"
    if T == 0:
        raise UserError(f"{args.run_dir}: the run has no frames to show")
    k0 = 0 if args.start is None else int(round(args.start / dt))
    if not 0 <= k0 < T:
        raise UserError(f"--start {args.start:g} s: its frame would lie outside {span} "
                        f"(--start may be 0 to {(T - 1) * dt:.2f} s)")
    if args.duration is not None and int(round(args.duration / dt)) < 1:
        raise UserError(f"--duration {args.duration:g} s shows no frame: it is shorter than one {dt:g} s frame")


def run(args) -> int:
    import math
    import sys
    from pathlib import Path

    from neuromap.errors import UserError
    from neuromap.report.animate import load_run, render

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise UserError(f"--out {out}: the animation must be a .gif or an .mp4 file")
    if out.exists() and out.is_dir():
        raise UserError(f"--out {out} is a directory")
    if args.start is not None and not math.isfinite(args.start):
        raise UserError(f"--start must be a number of seconds, got {args.start:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise UserError(f"--fps must be a positive number, got {args.fps:g}")
    run_data = load_run(args.run_dir)
    _window(args, len(run_data.v), run_data.dt)
    res = render(run_data, out, start_s=args.start or 0.0, duration_s=args.duration, step=args.step,
                 fps=args.fps, dpi=args.dpi, poster=args.poster)
    print(f"animate {args.run_dir}: {res['frames']} frames at {res['fps']:g} fps, {res['bytes'] / 1e3:.0f} kB; "
          f"wrote {out}", file=sys.stderr)
    return 0
