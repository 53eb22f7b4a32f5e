"""``thor-drake push-sweep`` and ``thor-drake bench wbc``.

push-sweep
    Bisects the largest push impulse (N s) a scenario survives in one
    direction: the push keeps the scenario's duration (0.1 s default) and
    start time (5 s default: after the single-support lift), its force is
    scaled; "survived" = not fallen and the DCM error back under 1 cm within
    2 s of the push end (against the true state).

bench wbc
    Per controller tick at 150 Hz-like smoothly varying double-support
    states (nominal crouch, every joint swaying a few degrees, the DCM
    reference drifting around the polygon centre; 8 contacts, 30 actuated
    DOF): dynamics terms + QP coefficient update + solve, median and p99 ms.
    In the same run the identical QPs (read back from the program) are
    solved with the ``quadprog`` package -- Goldfarb-Idnani, the QuadProg++
    algorithm of Sec. 3.4.5 -- and the ratio is reported; OSQP and
    Clarabel also report their median iteration count.  A second reference
    is ``quadprog.solve_qp`` alone on the prebuilt arrays of the same QPs
    (``raw_quadprog_ms_*``, ``tick_ratio_to_raw_quadprog``), and with the
    quadprog solver also the controller's own call alone
    (``raw_quadprog_factorized_ms_median``: G factorized, on its cached
    layout): the floor of a tick that solves with quadprog.
    ``solution_max_abs_diff`` is the largest difference between the
    tick's solution [qdd; rho] and the reference's (the QP read back from
    the program, laid out and solved by ``DenseQuadprog``).  Dissertation:
    800 Hz (1.25 ms) on a quad-core i7; goal 2 kHz (0.5 ms).
    ``faster_than_800hz`` asks the p99 tick, not the median, to beat
    1.25 ms.
"""

import json
import math
import sys
import time

import numpy as np

DIRECTIONS = {"x": (1.0, 0.0), "-x": (-1.0, 0.0), "y": (0.0, 1.0),
              "-y": (0.0, -1.0)}
#: Most bisection runs of push-sweep: --tolerance must be at least
#: --max-impulse / 2^(MAX_BISECTION_RUNS - 1), so a sweep is at most 12
#: simulations (each about 8 s simulated with the defaults).
MAX_BISECTION_RUNS = 12
#: Most controller ticks of ``bench wbc``: a tick and its quadprog
#: reference took about 2 ms on a busy 2-core machine, so 20 000 ticks
#: (66 times the default) take under a minute.
MAX_BENCH_TICKS = 20_000


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "push-sweep", help="largest push impulse a stand scenario survives",
        description="Bisect the largest push impulse (N s) survived by a "
        "scenario with the whole-body controller (not fallen, DCM error "
        "under 1 cm within 2 s of the push end).")
    p.add_argument("scenario", metavar="SCENARIO.yaml")
    p.add_argument("--direction", choices=sorted(DIRECTIONS), default="x",
                   help="push direction in world axes (x forward, y left)")
    p.add_argument("--max-impulse", type=float, default=60.0, metavar="NS",
                   help="upper end of the bisection (N s)")
    p.add_argument("--tolerance", type=float, default=2.0, metavar="NS",
                   help="stop when the bracket is narrower (N s)")
    p.add_argument("--after", type=float, default=2.5, metavar="S",
                   help="simulated time after the push end (s)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.key=value")
    p.add_argument("--json", action="store_true",
                   help="print the result as JSON (default: a summary)")
    p.set_defaults(func=_push_sweep)


def _push_sweep(args) -> int:
    from thor_drake.errors import ThorInputError
    from thor_drake.scenario import load_scenario

    for flag, v in (("--max-impulse", args.max_impulse),
                    ("--tolerance", args.tolerance),
                    ("--after", args.after)):
        if not (math.isfinite(v) and v > 0):
            raise ThorInputError(f"{flag} must be positive and finite, got "
                                 f"{v}")
    smallest = args.max_impulse / 2 ** (MAX_BISECTION_RUNS - 1)
    if args.tolerance < smallest:
        raise ThorInputError(
            f"--tolerance must be >= --max-impulse / "
            f"{2 ** (MAX_BISECTION_RUNS - 1)} ({smallest:g} N s), at most "
            f"{MAX_BISECTION_RUNS} runs; got {args.tolerance}")
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    check_sweep(scenario, after_s=args.after, after_name="--after")
    result = run_push_sweep(scenario=scenario, direction=args.direction,
                            max_impulse_ns=args.max_impulse,
                            tolerance_ns=args.tolerance, after_s=args.after)
    result["scenario"] = str(args.scenario)
    if args.json:
        json.dump(result, sys.stdout, indent=2, sort_keys=True)
        print()
    else:
        print(f"largest impulse survived ({args.direction}): "
              f"{result['impulse_ns']:.1f} N s "
              f"(bracket {result['bracket_ns']})")
    return 0


def check_sweep(scenario, *, after_s, after_name="after_s"):
    """The sweep's push and run length are usable (before any run).

    Raises:
        ThorInputError: no whole-body controller, a push of zero duration
            (its force would be infinite) or a run past
            MAX_SIMULATION_DURATION_S.
    """
    from thor_drake.control.controller import WholeBodyQp
    from thor_drake.errors import ThorInputError
    from thor_drake.scenario import Push, check_run_duration

    if not isinstance(scenario.controller, WholeBodyQp):
        raise ThorInputError("push-sweep needs a scenario with "
                             "controller: !WholeBodyQp")
    push = scenario.push or Push(time_s=5.0)
    if not push.duration_s > 0:
        raise ThorInputError(
            "push.duration_s must be > 0 for push-sweep (the force is the "
            f"impulse over the duration), got {push.duration_s:g}")
    check_run_duration(scenario, push.time_s + push.duration_s + after_s,
                       name=f"push.time_s + push.duration_s + {after_name}")


def push_trial(scenario, direction, impulse_ns, *, after_s=2.5):
    """One run with the push scaled to ``impulse_ns``; returns a dict."""
    import copy

    from thor_drake.run import run
    from thor_drake.scenario import Push

    check_sweep(scenario, after_s=after_s)
    s = copy.deepcopy(scenario)
    push = s.push or Push(time_s=5.0)
    dx, dy = DIRECTIONS[direction]
    force = impulse_ns / push.duration_s
    s.push = Push(body=push.body, time_s=push.time_s,
                  duration_s=push.duration_s,
                  force_n=[dx * force, dy * force, 0.0],
                  point_m=push.point_m)
    duration = push.time_s + push.duration_s + after_s
    m = run(scenario=s, duration=duration).metrics
    survived = (not m["fell"] and bool(m.get("dcm_recovered"))
                and m.get("dcm_recovery_time_s", math.inf) <= 2.0)
    return {"impulse_ns": float(impulse_ns), "force_n": float(force),
            "survived": bool(survived), "fell": bool(m["fell"]),
            "dcm_error_push_max_m": m.get("dcm_error_push_max_m"),
            "dcm_recovery_time_s": m.get("dcm_recovery_time_s"),
            "cop_margin_min_m": m.get("cop_margin_min_m"),
            "qp_failures": m.get("qp_failures")}


def run_push_sweep(*, scenario, direction="x", max_impulse_ns=60.0,
                   tolerance_ns=2.0, after_s=2.5) -> dict:
    """Bisection of the largest survived impulse (N s)."""
    trials = []
    lo, hi = 0.0, float(max_impulse_ns)
    top = push_trial(scenario, direction, hi, after_s=after_s)
    trials.append(top)
    if top["survived"]:
        lo = hi
    while hi - lo > tolerance_ns and not top["survived"]:
        mid = 0.5 * (lo + hi)
        t = push_trial(scenario, direction, mid, after_s=after_s)
        trials.append(t)
        if t["survived"]:
            lo = mid
        else:
            hi = mid
    push = scenario.push
    return {"direction": direction, "impulse_ns": lo,
            "bracket_ns": [lo, hi],
            "duration_s": push.duration_s if push else 0.1,
            "time_s": push.time_s if push else 5.0,
            "max_impulse_survived": bool(top["survived"]),
            "trials": trials}


# ---------------------------------------------------------------------------
# bench wbc
# ---------------------------------------------------------------------------
def add_bench_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "wbc", help="whole-body QP tick time vs quadprog",
        description="Whole-body controller tick (dynamics terms + QP update "
        "+ solve) over smoothly varying double-support states, with the "
        "same QPs solved by the quadprog package (Goldfarb-Idnani) as the "
        "same-run reference.")
    p.add_argument("--ticks", type=int, default=300)
    p.add_argument("--solver", default=None,
                   help="osqp, clarabel, proxsuite, quadprog or all "
                   "(default: the controller's default solver)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_bench_wbc)


def _bench_wbc(args) -> int:
    from thor_drake.control.wbc import SOLVERS, WbcConfig
    from thor_drake.errors import ThorInputError
    from thor_drake.schema import check_count, check_seed

    check_count("--ticks", args.ticks, 10, MAX_BENCH_TICKS)
    check_seed("--seed", args.seed)
    solver = WbcConfig().solver if args.solver is None else args.solver
    solvers = list(SOLVERS) if solver == "all" else [solver]
    for s in solvers:
        if s not in SOLVERS:
            raise ThorInputError(f"--solver must be one of {SOLVERS} or "
                                 f"'all', got {s!r}")
    out = {"ticks": args.ticks, "contacts": 8, "actuated_dof": 30,
           "dissertation_rate_hz": 800.0, "goal_rate_hz": 2000.0,
           "results": {}}
    for s in solvers:
        try:
            out["results"][s] = run_bench_wbc(solver=s, ticks=args.ticks,
                                              seed=args.seed)
        except ThorInputError as e:
            out["results"][s] = {"error": str(e)}
    if args.json:
        json.dump(out, sys.stdout, indent=2, sort_keys=True)
        print()
    else:
        for s, r in out["results"].items():
            if "error" in r:
                print(f"{s}: {r['error']}")
                continue
            print(f"{s}: tick {r['tick_ms_median']:.3f} ms median, "
                  f"{r['tick_ms_p99']:.3f} p99; solve/quadprog = "
                  f"{r['solve_ratio_to_quadprog']:.2f}; tick/raw "
                  f"quadprog.solve_qp = "
                  f"{r['tick_ratio_to_raw_quadprog']:.2f}")
    return 0


def bench_states(cm, ticks, seed=0, rate_hz=150.0):
    """Smoothly varying double-support states: nominal crouch, every joint
    swaying (amplitude 0.03 rad, 0.2-1 Hz), the pelvis rocking 1 deg."""
    from pydrake.math import RollPitchYaw

    rng = np.random.default_rng(seed)
    x0 = cm.default_state()
    f = rng.uniform(0.2, 1.0, size=30)
    ph = rng.uniform(0, 2 * np.pi, size=30)
    out = []
    for k in range(ticks):
        t = k / rate_hz
        x = x0.copy()
        w = 2 * np.pi * f
        x[cm.qi] += 0.03 * np.sin(w * t + ph)
        x[cm.nq + cm.vi] = 0.03 * w * np.cos(w * t + ph)
        rpy = np.radians(1.0) * np.sin(2 * np.pi * 0.5 * t + np.arange(3))
        q = RollPitchYaw(rpy).ToQuaternion()
        x[cm.base_q:cm.base_q + 4] = [q.w(), q.x(), q.y(), q.z()]
        x[cm.nq:cm.nq + 3] = np.radians(1.0) * np.pi * np.cos(
            2 * np.pi * 0.5 * t + np.arange(3))
        out.append(x)
    return out


def run_bench_wbc(*, solver="quadprog", ticks=300, seed=0) -> dict:
    """Times ``ticks`` controller ticks; the same QPs with quadprog."""
    from thor_drake import model
    from thor_drake.control.stand import StandBehavior, StandConfig
    from thor_drake.control.stand import initial_foot_poses
    from thor_drake.control.wbc import (ControllerModel, WbcConfig, WbcCore,
                                        DenseQuadprog)

    import quadprog

    cm = ControllerModel()
    core = WbcCore(WbcConfig(solver=solver), cm)
    q_nom = model.nominal_joint_positions()
    feet, R = initial_foot_poses(cm, q_nom)
    beh = StandBehavior(config=StandConfig(), foot_poses=feet, pelvis_R=R,
                        q_reference=q_nom)
    states = bench_states(cm, ticks, seed)
    reference = DenseQuadprog()
    integ = np.zeros(core.N_INTEGRALS)
    tau = np.zeros(30)
    t_dyn, t_upd, t_solve, t_tick, t_qp, diffs, fails = ([], [], [], [],
                                                         [], [], 0)
    iters = []
    t_raw, t_raw_f, x_diffs = [], [], []
    for k, x in enumerate(states):
        refs = beh.references(0.0)
        refs.dcm = refs.dcm + 0.01 * np.array(
            [np.sin(0.05 * k), np.cos(0.04 * k), 0.0])
        t0 = time.perf_counter()
        terms = cm.terms(x)
        t1 = time.perf_counter()
        rows, integ, _, _, _ = core.task_rows(terms, refs, integ)
        upper = np.full(8, core.rho_max)
        core.qp.update(terms, rows, upper)
        t2 = time.perf_counter()
        sol = core.qp.solve()
        t3 = time.perf_counter()
        if not sol.success:
            fails += 1
        if solver in ("osqp", "clarabel"):
            d = core.qp.last_result.get_solver_details()
            iters.append(d.iter if solver == "osqp" else d.iterations)
        t_dyn.append(t1 - t0)
        t_upd.append(t2 - t1)
        t_solve.append(t3 - t2)
        t_tick.append(t3 - t0)
        # Reference: the identical QP with quadprog (building its
        # constraint matrix included).
        m = core.qp.dense_matrices()
        t4 = time.perf_counter()
        ok, z, _ = reference.solve(*m)
        t5 = time.perf_counter()
        t_qp.append(t5 - t4)
        # Raw reference: quadprog.solve_qp alone on the prebuilt arrays of
        # the same QP (G, a, C, b, meq as DenseQuadprog laid them out).
        G, a = m[0].copy(), -m[1]
        C, b, meq = reference._Ct.copy(), reference._b.copy(), \
            reference._meq
        t6 = time.perf_counter()
        try:
            quadprog.solve_qp(G, a, C, b, meq)
        except ValueError:
            pass
        t_raw.append(time.perf_counter() - t6)
        if solver == "quadprog":
            # The controller's own call: factorized G on its cached
            # layout (CachedQuadprog.arrays), alone.
            f = [np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                 for v in core.qp.dense.arrays()]
            t7 = time.perf_counter()
            try:
                quadprog.solve_qp(*f, factorized=True)
            except ValueError:
                pass
            t_raw_f.append(time.perf_counter() - t7)
        if ok and sol.success:
            H, g = m[0], m[1]
            zz = np.concatenate([sol.qdd, sol.rho])
            fo = 0.5 * z @ H @ z + g @ z
            fs = 0.5 * zz @ H @ zz + g @ zz
            diffs.append(abs(fs - fo) / max(abs(fo), 1e-12))
            x_diffs.append(float(np.max(np.abs(zz - z))))
        tau = sol.tau if sol.success else tau

    def ms(a, p):
        return float(1e3 * np.percentile(np.asarray(a), p))
    res = {
        "solver": solver,
        "tick_ms_median": ms(t_tick, 50), "tick_ms_p99": ms(t_tick, 99),
        "dynamics_ms_median": ms(t_dyn, 50),
        "update_ms_median": ms(t_upd, 50),
        "solve_ms_median": ms(t_solve, 50), "solve_ms_p99": ms(t_solve, 99),
        "quadprog_solve_ms_median": ms(t_qp, 50),
        "quadprog_solve_ms_p99": ms(t_qp, 99),
        "failures": fails,
        "objective_rel_diff_max": float(max(diffs)) if diffs else None,
        "solution_max_abs_diff": float(max(x_diffs)) if x_diffs else None,
        "solver_iterations_median": float(np.median(iters)) if iters
        else None,
    }
    res["solve_ratio_to_quadprog"] = res["solve_ms_median"] / \
        res["quadprog_solve_ms_median"]
    res["raw_quadprog_ms_median"] = ms(t_raw, 50)
    res["raw_quadprog_ms_p99"] = ms(t_raw, 99)
    res["raw_quadprog_factorized_ms_median"] = (ms(t_raw_f, 50) if t_raw_f
                                                else None)
    res["tick_ratio_to_raw_quadprog"] = res["tick_ms_median"] / \
        res["raw_quadprog_ms_median"]
    res["solve_ratio_to_raw_quadprog"] = res["solve_ms_median"] / \
        res["raw_quadprog_ms_median"]
    res["tick_rate_hz_median"] = 1e3 / res["tick_ms_median"]
    res["tick_rate_hz_p99"] = 1e3 / res["tick_ms_p99"]
    res["faster_than_800hz"] = bool(res["tick_ms_p99"] < 1.25)
    return res
