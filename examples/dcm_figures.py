"""Writes PNGs in the style of the dissertation's Figs. 4.2-4.6.

fig4_2.png  CoM/eCMP height, alpha(t) and omega(t)   (Fig. 4.5 stairs plan)
fig4_3.png  lateral DCM/VRP, reverse-time, CoM solutions (2-step plan)
fig4_4.png  lateral DCM/VRP, reverse-time vs 0.5 s MPC   (2-step plan)
fig4_5.png  3-D DCM, CoM, VRP, eCMP with footholds     (Fig. 4.5 stairs plan)
fig4_6.png  DCM and contact force, time-varying vs constant omega

Usage: python examples/dcm_figures.py --out-dir OUT [--plan PLAN.yaml]
"""

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from thor_drake import io  # noqa: E402
from thor_drake.errors import ThorInputError  # noqa: E402
from thor_drake.planning import dcm, plots  # noqa: E402
from thor_drake.planning.footsteps import FootstepPlan  # noqa: E402

STAIRS = (Path(__file__).resolve().parents[1] / "diagrams" / "plans"
          / "fig4_5_stairs.yaml")


def run(*, out_dir, plan=STAIRS) -> list[Path]:
    """Computes all figures, then writes them; returns the paths."""
    out_dir = io.make_output_dir(out_dir)
    names = [f"fig4_{k}.png" for k in range(2, 7)]
    for n in names:
        io.check_writable(out_dir / n)
    fp = FootstepPlan.load(plan)
    tv = dcm.plan_dcm(fp)
    const = dcm.plan_dcm(fp, dcm.DcmPlannerConfig(constant_omega=True))
    figs = [plots.fig4_2(tv, fp), plots.fig4_3(), plots.fig4_4(),
            plots.fig4_5(tv, fp), plots.fig4_6(tv, const, fp)]
    paths = []
    for n, fig in zip(names, figs):
        io.save_figure_atomic(fig, out_dir / n, dpi=110)
        paths.append(out_dir / n)
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.
                                     RawDescriptionHelpFormatter)
    parser.add_argument("--out-dir", required=True)
    parser.add_argument("--plan", default=str(STAIRS),
                        help="footstep plan for Figs. 4.2, 4.5, 4.6")
    args = parser.parse_args(argv)
    try:
        for p in run(out_dir=args.out_dir, plan=args.plan):
            print(p)
    except ThorInputError as e:
        print(f"dcm_figures: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
