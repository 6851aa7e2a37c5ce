"""``neuromap animate RUN_DIR --out RUN.gif|RUN.mp4``: watch the student imitate.

Frame by frame, side by side: the expert's 40 ms event frame in the region of interest, the I10
image the SNN sees, the six neurons' membrane potentials and spikes, and the student hexapod from
above moving its legs (student.csv). GIF needs nothing extra (Pillow); MP4 needs ffmpeg.
"""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("animate", help="animation of a run: event frames, I10, membrane traces, student hexapod",
                       description=__doc__)
    p.add_argument("run_dir", help="run directory (from 'neuromap imitate')")
    p.add_argument("--out", required=True, help="animation file to write: .gif (Pillow) or .mp4 (ffmpeg)")
    p.add_argument("--start", type=float, default=0.0, help="first frame, seconds into the run (default 0)")
    p.add_argument("--duration", type=float, default=None, help="seconds to show (default: to the end)")
    p.add_argument("--step", type=int, default=1, help="show every STEP-th 40 ms frame (default 1)")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default: real time)")
    p.add_argument("--dpi", type=int, default=60, help="resolution (dots per inch of an 11x3 inch figure; default 60: 660x180 pixels)")
    p.add_argument("--poster", default=None, help="also write a still (the shown frame with the most lit I10 pixels) as a PNG here")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys
    from pathlib import Path

    from neuromap.errors import UserError
    from neuromap.report.animate import load_run, render

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise UserError(f"--out {out}: the animation must be a .gif or an .mp4 file")
    if out.exists() and out.is_dir():
        raise UserError(f"--out {out} is a directory")
    if args.duration is not None and args.duration <= 0:
        raise UserError("--duration must be positive")
    res = render(load_run(args.run_dir), out, start_s=args.start, duration_s=args.duration, step=args.step,
                 fps=args.fps, dpi=args.dpi, poster=args.poster)
    print(f"animate {args.run_dir}: {res['frames']} frames at {res['fps']:g} fps, {res['bytes'] / 1e3:.0f} kB; "
          f"wrote {out}", file=sys.stderr)
    return 0
