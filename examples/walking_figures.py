"""Walking figures: on cement (Figs. 2.17, 3.9-3.11) or over cinder
blocks (Fig. 4.8).

By default runs ``diagrams/walk_cement.yaml`` (the hardware gait: 0.175 m
steps of 3.5 s) and writes to --out-dir:

  fig3_9_dcm.png                DCM reference, estimated and true; VRP
  fig3_10_left_foot_force.png   left-foot normal force, QP and F/T
  fig3_11_cop.png               eCMP reference, optimized and F/T CoP
  fig2_17_hip_torques.png       hip yaw and roll torques of both legs,
                                commanded (feedforward) and applied
  walk_metrics.json
  walk.html                     (with --record) standalone Meshcat replay

With ``--fig 4.8`` runs ``diagrams/cinder_blocks.yaml`` (Sec. 4.6: 1.6 s
steps, 0.32 s double support, blocks 0.075 and 0.15 m tall) and writes

  fig4_8_dcm_vrp.png            x, y, z of the DCM reference, the true
                                DCM and the plan's VRP, with the soles
  walk_metrics.json

With ``--fig 3.12`` runs ``walk_cement.yaml``, ``walk_gravel.yaml`` and
``walk_grass.yaml`` (the same plan and controller block) and writes

  fig3_12_cop_error.png         horizontal CoP error norm of each walk
                                and its support state
  walk_metrics.json             {scenario: metrics}

--scenario walks another scenario with a !Walk behaviour for the cement
and 4.8 sets.

Usage: python examples/walking_figures.py --out-dir OUT [--fig 4.8]
       [--scenario SCENARIO.yaml] [--plan PLAN.yaml] [--duration S]
       [--record]
"""

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from thor_drake import io  # noqa: E402
from thor_drake.control.walk_plots import (plot_dcm_vrp, plot_walk,  # noqa
                                           walk_series)
from thor_drake.errors import ThorInputError  # noqa: E402
from thor_drake.run import run as run_scenario  # noqa: E402
from thor_drake.scenario import load_scenario  # noqa: E402

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
SCENARIO = DIAGRAMS / "walk_cement.yaml"
#: The figure sets of --fig and the scenario each walks by default.
FIGURES = {"cement": SCENARIO, "4.8": DIAGRAMS / "cinder_blocks.yaml",
           "3.12": (SCENARIO, DIAGRAMS / "walk_gravel.yaml",
                    DIAGRAMS / "walk_grass.yaml")}


def run(*, out_dir, plan=None, duration=None, record=False,
        scenario=None, fig="cement") -> dict:
    """Simulates, then writes the figures of ``fig`` ("cement": Figs.
    2.17, 3.9-3.11; "4.8": Fig. 4.8; "3.12": Fig. 3.12) and the metrics;
    returns the metrics."""
    if fig == "3.12":
        out_dir = io.make_output_dir(out_dir)
        overrides = [f"controller.behavior.plan={plan}"] if plan else []
        return _terrain_cop_errors(out_dir, overrides, duration)
    return run_result(out_dir=out_dir, plan=plan, duration=duration,
                      record=record, scenario=scenario, fig=fig).metrics


def run_result(*, out_dir, plan=None, duration=None, record=False,
               scenario=None, fig="cement"):
    """:func:`run` of one scenario ("cement" or "4.8"), returning its
    ``thor_drake.run.RunResult`` (metrics, diagram, context and loggers)
    for a caller that wants the logged series as well as the figures."""
    if fig not in FIGURES:
        raise ThorInputError(f"--fig must be one of {sorted(FIGURES)}, "
                             f"not {fig!r}")
    if fig == "3.12":
        raise ThorInputError("run_result runs one scenario (fig 'cement' "
                             "or '4.8'); Fig. 3.12's three walks: run()")
    out_dir = io.make_output_dir(out_dir)
    overrides = [f"controller.behavior.plan={plan}"] if plan else []
    s = load_scenario(scenario or FIGURES[fig], overrides=overrides)
    html = out_dir / "walk.html" if record else None
    result = run_scenario(scenario=s, duration=duration,
                          record=None if html is None else str(html),
                          metrics_path=str(out_dir / "walk_metrics.json"))
    series = walk_series(result)
    if fig == "4.8":
        plot_dcm_vrp(series, out_dir / "fig4_8_dcm_vrp.png")
    else:
        plot_walk(series, out_dir)
    return result


def _terrain_cop_errors(out_dir, overrides, duration) -> dict:
    """Fig. 3.12: the three terrain walks, one after the other."""
    import json

    from thor_drake.control.walk_plots import plot_cop_error

    series, fell, metrics = {}, {}, {}
    for path in FIGURES["3.12"]:
        name = path.stem
        result = run_scenario(scenario=load_scenario(path,
                                                     overrides=overrides),
                              duration=duration)
        series[name] = walk_series(result)
        m = result.metrics
        fell[name] = m.get("fell_time_s") if m.get("fell") else None
        metrics[name] = m
    plot_cop_error(series, out_dir / "fig3_12_cop_error.png", fell=fell)
    io.write_atomic(out_dir / "walk_metrics.json",
                    json.dumps(metrics, indent=1, default=float))
    return metrics


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out-dir", required=True, help="output folder")
    p.add_argument("--fig", choices=sorted(FIGURES), default="cement",
                   help="cement: Figs. 2.17, 3.9-3.11 on walk_cement.yaml "
                   "(default); 4.8: Fig. 4.8 on cinder_blocks.yaml; 3.12: "
                   "Fig. 3.12 on the cement, gravel and grass walks")
    p.add_argument("--scenario", default=None,
                   help="another walking scenario (default the figure "
                   "set's)")
    p.add_argument("--plan", default=None,
                   help="another footstep plan (default the scenario's)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time (s); default the scenario's")
    p.add_argument("--record", action="store_true",
                   help="also write a standalone Meshcat recording")
    args = p.parse_args(argv)
    try:
        m = run(out_dir=args.out_dir, plan=args.plan,
                duration=args.duration, record=args.record,
                scenario=args.scenario, fig=args.fig)
    except ThorInputError as e:
        print(f"walking_figures: error: {e}", file=sys.stderr)
        return 2
    print(f"steps {m['steps_completed']}/{m['steps_planned']}, fell "
          f"{m['fell']}, DCM error RMS {m['dcm_error_rms_m']:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
