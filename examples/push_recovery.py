"""Push recovery on one foot, in the style of Figs. 3.6-3.7.

Runs ``diagrams/stand_single.yaml`` (shift over the right foot, lift the
left foot 5 cm, then a 200 N / 0.1 s push on the torso's back at t = 5 s)
with the whole-body QP controller and writes to --out-dir:

  fig3_7_push_response.png  DCM (reference, estimated, true), VRP command,
                            optimized and F/T-measured CoP, DCM error
  push_recovery_metrics.json
  push_recovery.html        (with --record) standalone Meshcat replay

Usage: python examples/push_recovery.py --out-dir OUT [--force 200]
       [--duration 7.5] [--record]
"""

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from thor_drake import io  # noqa: E402
from thor_drake.control.plots import (plot_push_response,  # noqa: E402
                                      push_response_series)
from thor_drake.errors import ThorInputError  # noqa: E402
from thor_drake.run import run as run_scenario  # noqa: E402
from thor_drake.scenario import load_scenario  # noqa: E402

SCENARIO = (Path(__file__).resolve().parents[1] / "diagrams"
            / "stand_single.yaml")


def run(*, out_dir, force_n=200.0, duration=7.5, record=False,
        scenario=SCENARIO) -> dict:
    """Simulates, then writes the figure and metrics; returns the metrics."""
    out_dir = io.make_output_dir(out_dir)
    fig_path = out_dir / "fig3_7_push_response.png"
    metrics_path = out_dir / "push_recovery_metrics.json"
    html = out_dir / "push_recovery.html" if record else None
    for p in (fig_path, metrics_path) + ((html,) if html else ()):
        io.check_writable(p)
    s = load_scenario(scenario, overrides=[
        f"push.force_n=[{float(force_n)}, 0.0, 0.0]"])
    result = run_scenario(scenario=s, duration=duration,
                          record=str(html) if html else None)
    plot_push_response(push_response_series(result), fig_path,
                       title=f"Right-foot balance, {force_n:g} N x "
                       f"{s.push.duration_s:g} s push on the torso's back")
    io.write_json(metrics_path, result.metrics)
    return result.metrics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--force", type=float, default=200.0,
                    help="push force on the torso (N), 0.1 s")
    ap.add_argument("--duration", type=float, default=7.5)
    ap.add_argument("--record", action="store_true")
    args = ap.parse_args(argv)
    try:
        m = run(out_dir=args.out_dir, force_n=args.force,
                duration=args.duration, record=args.record)
    except ThorInputError as e:
        print(f"push_recovery: error: {e}", file=sys.stderr)
        return 2
    print({k: m.get(k) for k in ("fell", "dcm_error_push_max_m",
                                 "dcm_recovery_time_s", "cop_margin_min_m",
                                 "qp_failures")})
    return 0


if __name__ == "__main__":
    sys.exit(main())
