"""CLI: ``thor-drake dcm-plan`` and ``thor-drake bench dcm``.

``dcm-plan PLAN.yaml [--constant-omega] [--out TRAJ.npz] [--plot OUT.png]
[--json]`` plans the time-varying DCM for a footstep plan.  The npz holds
``t``, ``ecmp``, ``vrp``, ``omega``, ``omega_dot``, ``dcm``, ``dcm_dot``,
``com``, ``com_dot`` (K x 3 where spatial; ``com`` from forward integration
of eq. 4.7).  The JSON holds ``plan_ms`` (median over ``--repeat`` runs),
``horizon_s`` and the consistency figures of
:func:`thor_drake.planning.dcm.consistency`.

``bench dcm --json`` times the Sec. 4.6 case (6.0 s horizon, 0.5 s MPC,
5 ms samples; the dissertation reports about 2 ms on a 3.7 GHz i7) and
pydrake's ZmpPlanner on the same footsteps on flat ground, in the same run.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from thor_drake.errors import ThorInputError
from thor_drake.schema import check_count, check_plot_path, writing

#: Most planner runs for a median: 1000 runs of the 1 ms Sec. 4.6 case
#: take 1 s (the ZmpPlanner benchmark runs each of its 4 timings this often).
MAX_REPEAT = 1000

#: The 6 s benchmark plan of Sec. 4.6.
BENCH_PLAN = (Path(__file__).resolve().parents[2] / "diagrams" / "plans"
              / "bench_6s_flat.yaml")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "dcm-plan", help="plan the time-varying DCM for a footstep plan",
        description="Plans the time-varying DCM (Ch. 4) for a footstep "
        "plan: eCMP, CoM height, omega, VRP, DCM (reverse-time RK2 + 0.5 s "
        "MPC) and CoM.  Writes TRAJ.npz (t, ecmp, vrp, omega, omega_dot, "
        "dcm, dcm_dot, com, com_dot) and a summary plot on request.")
    p.add_argument("plan", metavar="PLAN.yaml", help="footstep plan file")
    p.add_argument("--constant-omega", action="store_true",
                   help="time-invariant DCM: omega = sqrt(g / com_height_m)")
    p.add_argument("--out", metavar="TRAJ.npz", help="write the trajectory")
    p.add_argument("--plot", metavar="OUT.png", help="write a summary plot")
    p.add_argument("--repeat", type=int, default=20,
                   help="planner runs for the plan_ms median (default 20)")
    p.add_argument("--json", action="store_true",
                   help="print the figures as JSON")
    p.set_defaults(func=_dcm_plan_main)


def add_bench_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "dcm", help="DCM planner (6 s / 0.5 s MPC / 5 ms) vs ZmpPlanner",
        description="Times the DCM planner on the 6.0 s horizon / 0.5 s "
        "MPC / 5 ms case of Sec. 4.6 and pydrake's ZmpPlanner on the same "
        "flat footsteps; reports both medians and their ratio.")
    p.add_argument("--repeat", type=int, default=200,
                   help="timed runs per planner (default 200)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_bench_main)


def _median_ms(fn, repeat: int) -> float:
    fn()                                   # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


def run_dcm_plan(*, plan, constant_omega=False, out=None, plot=None,
                 repeat=20) -> dict:
    """Plans the DCM for PLAN.yaml; writes the npz and/or the plot; returns
    the JSON figures.  Output paths are checked before any work, and files
    are written only after everything has been computed."""
    from thor_drake import io
    from thor_drake.planning import dcm
    from thor_drake.planning.footsteps import FootstepPlan

    check_count("--repeat", repeat, 1, MAX_REPEAT)
    io.check_outputs({"--out": out, "--plot": plot})
    if plot is not None:
        check_plot_path(plot)
    fp = FootstepPlan.load(plan)
    cfg = dcm.DcmPlannerConfig(constant_omega=constant_omega)
    traj = dcm.plan_dcm(fp, cfg)
    plan_ms = _median_ms(lambda: dcm.plan_dcm(fp, cfg), repeat)
    fig = None
    if plot is not None:
        from thor_drake.planning import plots
        fig = plots.summary(traj, fp)
    result = {
        "plan": str(plan),
        "plan_ms": plan_ms,
        "repeat": repeat,
        "horizon_s": traj.horizon_s,
        "dt_s": traj.dt,
        "samples": len(traj.t),
        "mpc_steps": traj.mpc_steps,
        "constant_omega": constant_omega,
        "consistency": dcm.consistency(traj),
        "outputs": {},
    }
    if out is not None:
        with writing(out):
            io.save_npz_atomic(out, **traj.arrays())
        result["outputs"]["npz"] = str(out)
    if fig is not None:
        with writing(plot):
            io.save_figure_atomic(fig, plot, dpi=110)
        result["outputs"]["plot"] = str(plot)
    return result


def _dcm_plan_main(args) -> int:
    r = run_dcm_plan(plan=args.plan, constant_omega=args.constant_omega,
                     out=args.out, plot=args.plot, repeat=args.repeat)
    if args.json:
        print(json.dumps(r, indent=2, sort_keys=True))
    else:
        c = r["consistency"]
        print(f"{r['plan']}: {r['samples']} samples over {r['horizon_s']:g} s"
              f", plan {r['plan_ms']:.3f} ms (median of {r['repeat']}), "
              f"eq. 4.10 residual {c['dcm_residual_max']:.2e} m/s, MPC "
              f"junction gap {c['junction_gap_m']:.2e} m")
    return 0


def zmp_reference(fp):
    """The same eCMP (= ZMP) plan as a 2-D pydrake PiecewisePolynomial
    (cubic Hermite, zero slopes at the breaks)."""
    from pydrake.trajectories import PiecewisePolynomial

    from thor_drake.planning import dcm

    e = dcm.ecmp_plan(fp)
    samples = np.vstack([e.start, e.end[-1:]])[:, :2].T
    return PiecewisePolynomial.CubicHermite(e.breaks, samples,
                                            np.zeros_like(samples))


def run_bench_dcm(*, repeat=200, plan=None) -> dict:
    """Times plan_dcm on the 6.0 s / 0.5 s MPC / 5 ms case of Sec. 4.6 and
    pydrake.planning.ZmpPlanner.Plan on the same (flat) footsteps and ZMP
    plan (CoM height 0.8 m, Q = I, R = 1e-4 I); reports both medians and
    their ratio."""
    from pydrake.planning import ZmpPlanner

    from thor_drake.planning import dcm
    from thor_drake.planning.footsteps import FootstepPlan

    check_count("--repeat", repeat, 1, MAX_REPEAT)
    fp = FootstepPlan.load(plan or BENCH_PLAN)
    z = {s.pose[2] for s in fp.steps} | {fp.initial_left_foot[2],
                                          fp.initial_right_foot[2]}
    if len(z) != 1:
        raise ThorInputError("the ZmpPlanner comparison needs a flat plan")
    cfg = dcm.DcmPlannerConfig()
    traj = dcm.plan_dcm(fp, cfg)
    dcm_ms = _median_ms(lambda: dcm.plan_dcm(fp, cfg), repeat)
    const_cfg = dcm.DcmPlannerConfig(constant_omega=True)
    dcm_const_ms = _median_ms(lambda: dcm.plan_dcm(fp, const_cfg), repeat)

    x0 = fp.initial_com_position()
    x0 = np.array([x0[0], x0[1], 0.0, 0.0])
    height = fp.com_height_m
    planner = ZmpPlanner()
    drake_log = logging.getLogger("drake")
    old = drake_log.level
    # ZmpPlanner warns that the ZMP "does not end in a stationary
    # condition" because the last cubic moves (it ends with zero slope).
    drake_log.setLevel(logging.ERROR)
    try:
        zmp_d = zmp_reference(fp)
        zmp_ms = _median_ms(lambda: planner.Plan(
            zmp_d, x0, height, dcm.GRAVITY, np.eye(2), 1e-4 * np.eye(2)),
            repeat)
        zmp_with_build_ms = _median_ms(lambda: ZmpPlanner().Plan(
            zmp_reference(fp), x0, height, dcm.GRAVITY, np.eye(2),
            1e-4 * np.eye(2)), repeat)
    finally:
        drake_log.setLevel(old)
    # Agreement of the two CoM plans on flat ground (horizontal), a sanity
    # figure: ZmpPlanner uses a fixed height, ours the quintic height plan.
    com_zmp = np.array([np.ravel(planner.get_nominal_com(t)) for t in traj.t])
    diff = np.linalg.norm(com_zmp - traj.com[:, :2], axis=1)
    return {
        "case": "6.0 s horizon, 0.5 s MPC, 5 ms samples (Sec. 4.6)",
        "plan": str(plan or BENCH_PLAN),
        "repeat": repeat,
        "horizon_s": traj.horizon_s,
        "samples": len(traj.t),
        "mpc_steps": traj.mpc_steps,
        "dcm_plan_ms": dcm_ms,
        "dcm_plan_constant_omega_ms": dcm_const_ms,
        "zmp_planner_ms": zmp_ms,
        "zmp_planner_with_build_ms": zmp_with_build_ms,
        "ratio_dcm_over_zmp": dcm_ms / zmp_ms,
        "dissertation_ms": 2.0,
        "com_xy_max_diff_vs_zmp_planner_m": float(diff.max()),
        "consistency": dcm.consistency(traj),
    }


def _bench_main(args) -> int:
    r = run_bench_dcm(repeat=args.repeat)
    if args.json:
        print(json.dumps(r, indent=2, sort_keys=True))
    else:
        print(f"DCM plan {r['dcm_plan_ms']:.3f} ms, ZmpPlanner "
              f"{r['zmp_planner_ms']:.3f} ms, ratio "
              f"{r['ratio_dcm_over_zmp']:.2f} (dissertation: 2 ms)")
    return 0
