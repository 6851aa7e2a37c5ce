"""The realism statistics of the default synthetic recording, printed (the README quotes them).

    python -m neuromap.events.synth.realism [--noise-hz 0.1 1 5] [--seed 0] [--gait train] [--json]
"""
from __future__ import annotations


def main(argv=None) -> int:
    """``python -m neuromap.events.synth.realism [--noise-hz 0.1 1 5] [--seed 0] [--gait train]``: the
    realism statistics of the default recording (as quoted in the README), one line per noise rate."""
    import argparse
    import json
    import time

    from neuromap.events.synth.engine import synthesize
    from neuromap.events.synth.stats import block_stats, robot_roi

    ap = argparse.ArgumentParser(prog="python -m neuromap.events.synth.realism", description=main.__doc__.splitlines()[0])
    ap.add_argument("--noise-hz", type=float, nargs="+", default=[0.1, 1.0, 5.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gait", default="train")
    ap.add_argument("--json", action="store_true", help="print the full statistics as JSON")
    a = ap.parse_args(argv)
    for hz in a.noise_hz:
        c = time.process_time()
        rec, truth = synthesize(a.gait, loops=1, seed=a.seed, noise_hz=hz)
        cpu = time.process_time() - c
        s = block_stats(rec, truth)
        shifted = [block_stats(rec, truth, roi=robot_roi(truth, rec.sensor_size, 600, off))
                   for off in ((3, 0), (5, 5), (0, 7), (-4, 2), (9, 9))]
        dur = rec.duration_us / 1e6
        if a.json:
            print(json.dumps({"noise_hz": hz, "events_per_s": len(rec) / dur, "cpu_s": cpu, **s,
                              "shifted_min_lit": [x["min_lit_per_movement"] for x in shifted]}))
            continue
        print(f"noise {hz:g} Hz/px: {len(rec) / dur:,.0f} events/s ({rec.meta['stats']['signal_events']:,} signal, "
              f"{rec.meta['stats']['noise_events']:,} noise in {dur:g} s; {cpu:.1f} s CPU) | moving frames "
              f"{s['moving_frames']}: lit blocks mean {s['moving_mean']:.2f}, median {s['moving_median']:g}, "
              f"max {s['moving_max']}, 0: {s['moving_frac_0']:.1%}, 1-3: {s['moving_frac_1_3']:.1%}, "
              f">3: {s['moving_frac_gt3']:.1%} (histogram {s['moving_hist']}) | idle frames {s['idle_frames']}: "
              f"mean {s['idle_mean']:.3f}, max {s['idle_max']} | per movement >= {s['min_lit_per_movement']} lit, "
              f"on the moving leg {s['blocks_on_moving_leg_frac']:.0%} | shifted windows: 1-3 on "
              f"{min(x['moving_frac_1_3'] for x in shifted):.0%}-{max(x['moving_frac_1_3'] for x in shifted):.0%}, "
              f"per movement >= {min(x['min_lit_per_movement'] for x in shifted)} lit")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
