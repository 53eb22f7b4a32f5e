"""The walking metric table: every walking scenario, one run each.

Runs the scenarios (default: every ``diagrams/*.yaml`` whose behaviour is
``!Walk``, plus the balance board's stand), one after the other in this
process, and writes a Markdown table of the figures a reader compares
across terrains (docs/metrics.md defines them) and the metrics of every
run as JSON:

  walking_table.md     one row per scenario
  walking_table.json   {scenario: metrics}

Usage: python examples/walking_table.py --out-dir OUT [SCENARIO.yaml ...]
       [--duration S] [--set key=value ...]
"""

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from thor_drake import io  # noqa: E402
from thor_drake.errors import ThorInputError  # noqa: E402
from thor_drake.run import run as run_scenario  # noqa: E402
from thor_drake.scenario import load_scenario  # noqa: E402

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
#: The scenarios of the table, in the order of docs/walking.md.
SCENARIOS = ("walk_cement.yaml", "walk_cement_sea.yaml", "walk_gravel.yaml",
             "walk_grass.yaml", "walk_debris.yaml", "cinder_blocks.yaml",
             "toe_off.yaml", "balance_board.yaml")

#: (column header, metric key, format); a missing metric prints "-".
COLUMNS = (
    ("steps", "steps_completed", "{}"),
    ("fell (s)", "fell_time_s", "{:.1f}"),
    ("final error (cm)", "final_position_error_m", "{:.1f}", 100.0),
    ("DCM error RMS / max (mm)", ("dcm_error_rms_m", "dcm_error_max_m"),
     "{:.1f} / {:.1f}", 1000.0),
    ("CoP error RMS (mm)", "cop_error_rms_m", "{:.1f}", 1000.0),
    ("touchdown latency max (ms)", "touchdown_latency_ms_max", "{:.0f}"),
    ("early / late touchdowns", ("early_touchdowns", "late_touchdowns"),
     "{} / {}"),
    ("toe-offs", "toe_offs", "{}"),
    ("swing collisions", "swing_collisions", "{}"),
    ("torque saturation ticks", "torque_saturation_ticks", "{}"),
    ("leg joint margin (deg)", "leg_joint_limit_margin_min_deg", "{:.1f}"),
    ("QP failures", "qp_failures", "{}"),
    ("real-time factor", "real_time_factor", "{:.2f}"),
)


def cell(metrics: dict, column) -> str:
    """One table cell: the column's metric(s) formatted, "-" if absent."""
    keys = column[1] if isinstance(column[1], tuple) else (column[1],)
    scale = column[3] if len(column) > 3 else 1.0
    vals = [metrics.get(k) for k in keys]
    if any(v is None for v in vals):
        return "-"
    if scale != 1.0:
        vals = [scale * v for v in vals]
    return column[2].format(*vals)


def table(results: dict) -> str:
    """Markdown table: a row per scenario, a column per COLUMNS entry."""
    head = "| scenario | " + " | ".join(c[0] for c in COLUMNS) + " |"
    rule = "|---" * (len(COLUMNS) + 1) + "|"
    rows = [f"| `{name}` | " + " | ".join(cell(m, c) for c in COLUMNS)
            + " |" for name, m in results.items()]
    return "\n".join([head, rule] + rows) + "\n"


def run(*, out_dir, scenarios=None, duration=None, overrides=()) -> dict:
    """Runs the scenarios and writes the table and the JSON; returns
    {scenario file name: metrics}."""
    out_dir = io.make_output_dir(out_dir)
    paths = [Path(p) for p in scenarios] if scenarios else [
        DIAGRAMS / name for name in SCENARIOS]
    for p in paths:
        if not p.is_file():
            raise ThorInputError(f"no scenario file {p}")
    results = {}
    for p in paths:
        r = run_scenario(scenario=load_scenario(p, overrides=list(
            overrides)), duration=duration)
        results[p.name] = r.metrics
        print(f"{p.name}: steps {r.metrics.get('steps_completed')}, "
              f"fell {r.metrics.get('fell')}", file=sys.stderr)
    io.write_atomic(out_dir / "walking_table.md", table(results))
    io.write_atomic(out_dir / "walking_table.json",
                    json.dumps(results, indent=1, default=float))
    return results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenarios", nargs="*",
                   help="scenario files (default: the walking scenarios)")
    p.add_argument("--out-dir", required=True, help="output folder")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of every run (s); default each "
                   "scenario's")
    p.add_argument("--set", action="append", default=[],
                   metavar="KEY=VALUE", help="override on every scenario")
    args = p.parse_args(argv)
    try:
        run(out_dir=args.out_dir, scenarios=args.scenarios,
            duration=args.duration, overrides=args.set)
    except ThorInputError as e:
        print(f"walking_table: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
