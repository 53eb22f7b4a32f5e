"""``thor-drake bench NAME --json``: performance figures as JSON.

Timings are never asserted in tests.  Each benchmark measures a reference in
the same run (for example Drake's ZmpPlanner next to our DCM planner, or the
``quadprog`` package next to the whole-body QP) and reports the ratio, so the
figures mean something on any machine.

Each benchmark module exposes ``add_bench_parser(subparsers)`` and sets
``func`` on its parser; list it in ``BENCH_MODULES``.
"""

import contextlib
import importlib
import json
import math
import sys
import time

import numpy as np

BENCH_MODULES = [
    "thor_drake.planning.commands",
    "thor_drake.control.commands",
]


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench", help="performance benchmarks (JSON figures with a reference)")
    sub = parser.add_subparsers(dest="bench", metavar="NAME")
    sub.required = True
    add_sim_bench_parser(sub)
    for name in BENCH_MODULES:
        importlib.import_module(name).add_bench_parser(sub)


# ---------------------------------------------------------------------------
# bench sim
# ---------------------------------------------------------------------------
#: Most repeats of ``bench sim`` (each a stack run and a bare-plant run).
MAX_SIM_REPEATS = 9

#: LeafSystem declarations whose callback is timed: method name ->
#: (position of the callback among the arguments after ``self``, its
#: keyword name).
TIMED_DECLARATIONS = {
    "DeclarePeriodicDiscreteUpdateEvent": (2, "update"),
    "DeclarePeriodicUnrestrictedUpdateEvent": (2, "update"),
    "DeclarePeriodicPublishEvent": (2, "publish"),
    "DeclarePerStepPublishEvent": (0, "publish"),
    "DeclareForcedPublishEvent": (0, "publish"),
    "DeclareInitializationDiscreteUpdateEvent": (0, "update"),
    "DeclareInitializationUnrestrictedUpdateEvent": (0, "update"),
    "DeclareInitializationPublishEvent": (0, "publish"),
    "DeclareVectorOutputPort": (2, "calc"),
    "DeclareAbstractOutputPort": (2, "calc"),
}


class CallbackTimers:
    """Wall time spent in the Python callbacks of each LeafSystem.

    Inside ``with timers.instrument():`` every LeafSystem that declares an
    event handler or an output-port calculation (the declarations of
    :data:`TIMED_DECLARATIONS`) gets that callback wrapped in a timer.
    Systems built outside the block are untouched, so a normal run pays
    nothing.  Times are exclusive: a callback that evaluates another
    system's Python output port is not charged for that port's time.
    Cache-entry producers are charged to the callback that evaluates them.
    """

    def __init__(self):
        self._systems = {}    # id(system) -> [system, seconds, calls]
        self._stack = []      # child time of each open callback

    def reset(self):
        self._systems.clear()
        self._stack.clear()

    def _wrap(self, system, fn):
        record = self._systems.setdefault(id(system), [system, 0.0, 0])
        stack = self._stack
        clock = time.perf_counter

        def timed(*args):
            stack.append(0.0)
            t0 = clock()
            try:
                return fn(*args)
            finally:
                dt = clock() - t0
                record[1] += dt - stack.pop()
                record[2] += 1
                if stack:
                    stack[-1] += dt
        return timed

    @contextlib.contextmanager
    def instrument(self):
        from pydrake.systems.framework import LeafSystem

        originals = {n: getattr(LeafSystem, n) for n in TIMED_DECLARATIONS}

        def patched(name, original):
            index, keyword = TIMED_DECLARATIONS[name]

            def declare(system, *args, **kwargs):
                if keyword in kwargs:
                    kwargs[keyword] = self._wrap(system, kwargs[keyword])
                elif len(args) > index and callable(args[index]):
                    args = list(args)
                    args[index] = self._wrap(system, args[index])
                return original(system, *args, **kwargs)
            return declare

        for name, original in originals.items():
            setattr(LeafSystem, name, patched(name, original))
        try:
            yield self
        finally:
            for name, original in originals.items():
                setattr(LeafSystem, name, original)

    def breakdown(self):
        """{system path: (seconds, calls)} of the timed systems."""
        out = {}
        for system, seconds, calls in self._systems.values():
            name = (system.GetSystemPathname().lstrip(":")
                    or system.get_name())
            s, c = out.get(name, (0.0, 0))
            out[name] = (s + seconds, c + calls)
        return out


def build_bare_plant(scenario):
    """The scenario's plant alone: the same time step, contact model, sole
    and terrain (:func:`thor_drake.station.add_world_plant`), every joint
    held at the initial posture by the plant's built-in PD with the
    posture-hold gains (:class:`thor_drake.scenario.JointGains`).

    Returns:
        (diagram, plant).
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from thor_drake import conventions as cv
    from thor_drake.builder import joint_gain_vectors
    from thor_drake.scenario import JointGains
    from thor_drake.station import add_world_plant

    k, d = joint_gain_vectors(JointGains())
    gains = {j: (k[i], d[i]) for i, j in enumerate(cv.CONTROLLED_JOINTS)}
    b = DiagramBuilder()
    plant, _, robot, terrain = add_world_plant(b, scenario, pd_gains=gains)
    q0 = _initial_joint_positions(scenario)
    # [q_d; v_d] in actuator order (the plant's desired-state layout).
    qd = []
    for i in plant.GetJointActuatorIndices(robot):
        joint = plant.get_joint_actuator(i).joint()
        name = joint.name()
        qd.append(q0[cv.CONTROLLED_JOINTS.index(name)]
                  if name in cv.CONTROLLED_JOINTS else 0.0)
    desired = b.AddSystem(ConstantVectorSource(
        np.concatenate([qd, np.zeros(len(qd))])))
    desired.set_name("desired_state")
    b.Connect(desired.get_output_port(),
              plant.get_desired_state_input_port(robot))
    zero = b.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuators())))
    zero.set_name("actuation")
    b.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    diagram = b.Build()
    diagram.set_name("bare_plant")
    return diagram, plant, robot, terrain


def _initial_joint_positions(scenario):
    from thor_drake import model

    return model.nominal_joint_positions(scenario.initial.crouch_rad)


def _pelvis_z(plant, context):
    from thor_drake import conventions as cv

    body = plant.GetBodyByName(cv.PELVIS_BODY)
    return float(body.EvalPoseInWorld(context).translation()[2])


def _timed_advance(diagram, context_setup, duration, seed):
    """Simulates ``duration`` s; returns (AdvanceTo wall time, context)."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from thor_drake.station import quiet_drake_warnings

    with quiet_drake_warnings():
        simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    context_setup(context)
    simulator.set_target_realtime_rate(0.0)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - t0, context


def stack_trial(scenario, duration, timers):
    """One timed run of the full stack; (wall s, pelvis drop m,
    breakdown)."""
    from thor_drake.builder import build_diagram, set_initial_conditions

    timers.reset()
    with timers.instrument():
        built = build_diagram(scenario)
    plant = built.info.plant
    z0 = []

    def setup(context):
        set_initial_conditions(built, context)
        z0.append(_pelvis_z(plant, built.plant_context(context)))
    wall, context = _timed_advance(built.diagram, setup, duration,
                                   scenario.random_seed)
    drop = z0[0] - _pelvis_z(plant, built.plant_context(context))
    return wall, drop, timers.breakdown()


def plant_trial(scenario, duration):
    """One timed run of the bare plant; (wall s, pelvis drop m)."""
    from thor_drake import model

    diagram, plant, robot, terrain = build_bare_plant(scenario)
    s = scenario
    z0 = []

    def setup(context):
        ctx = plant.GetMyContextFromRoot(context)
        model.set_standing_state(
            plant, ctx, _initial_joint_positions(s), model_instance=robot,
            ground_height=terrain.height_at(*s.initial.xy_m),
            drop_height=s.initial.drop_height_m, xy=s.initial.xy_m,
            yaw=s.initial.yaw_rad)
        z0.append(_pelvis_z(plant, ctx))
    wall, context = _timed_advance(diagram, setup, duration, s.random_seed)
    drop = z0[0] - _pelvis_z(plant, plant.GetMyContextFromRoot(context))
    return wall, drop


def run_bench_sim(*, scenario, duration, repeats=3) -> dict:
    """The stack and its bare plant, ``repeats`` interleaved pairs.

    Returns the figures of ``thor-drake bench sim`` (see its help)."""
    timers = CallbackTimers()
    stack, plant, ratios, breakdowns, drops = [], [], [], [], []
    for _ in range(repeats):
        w, drop_s, parts = stack_trial(scenario, duration, timers)
        p, drop_p = plant_trial(scenario, duration)
        stack.append(w)
        plant.append(p)
        ratios.append(w / p)
        breakdowns.append(parts)
        drops.append((drop_s, drop_p))
    k = int(np.argsort(stack)[len(stack) // 2])    # the median stack run
    stack_wall, plant_wall = float(np.median(stack)), float(np.median(plant))
    parts = breakdowns[k]
    python_s = sum(s for s, _ in parts.values())
    calls = sum(c for _, c in parts.values())
    systems = {
        name: {"wall_s": s, "share": s / stack[k], "calls": c,
               "us_per_call": 1e6 * s / c if c else None}
        for name, (s, c) in sorted(parts.items(), key=lambda i: -i[1][0])}
    outside = stack[k] - python_s
    systems["(plant, C++ systems, framework)"] = {
        "wall_s": outside, "share": outside / stack[k], "calls": None,
        "us_per_call": None}
    return {
        "duration_s": float(duration),
        "repeats": repeats,
        "time_step_s": scenario.plant.time_step,
        "contact_model": scenario.plant.contact_model,
        "stack_wall_s": stack_wall,
        "plant_wall_s": plant_wall,
        "stack_wall_runs_s": stack,
        "plant_wall_runs_s": plant,
        "overhead_ratio": float(np.median(ratios)),
        "overhead_ratio_runs": ratios,
        "overhead_s_per_s": (stack_wall - plant_wall) / duration,
        "real_time_factor": duration / stack_wall,
        "plant_real_time_factor": duration / plant_wall,
        "python_callback_s": python_s,
        "python_callback_share": python_s / stack[k],
        "python_callbacks_per_simulated_ms": calls / (1e3 * duration),
        "systems": systems,
        "stack_pelvis_drop_m": drops[k][0],
        "plant_pelvis_drop_m": drops[k][1],
    }


def add_sim_bench_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sim", help="whole-stack simulation time vs the bare plant",
        description="Simulates a scenario, then the same plant (time step, "
        "contact model, sole, terrain, initial posture) under Drake's "
        "built-in joint PD only, in interleaved pairs; reports both wall "
        "times, their ratio (median of the pairs), the overhead per "
        "simulated second and each LeafSystem's share of the stack run "
        "(timers around its Python callbacks).")
    p.add_argument("scenario", metavar="SCENARIO.yaml")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.key=value")
    p.add_argument("--duration", type=float, default=2.0, metavar="S",
                   help="simulated time per run (s, default 2)")
    p.add_argument("--repeats", type=int, default=3,
                   help="stack/plant pairs (default 3; the ratio is their "
                   "median)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_bench_sim)


def _bench_sim(args) -> int:
    from thor_drake.errors import ThorInputError
    from thor_drake.scenario import check_run_duration, load_scenario
    from thor_drake.schema import check_count

    check_count("--repeats", args.repeats, 1, MAX_SIM_REPEATS)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ThorInputError(f"--duration must be positive and finite, got "
                             f"{args.duration}")
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    check_run_duration(scenario, args.duration, name="--duration")
    r = run_bench_sim(scenario=scenario, duration=args.duration,
                      repeats=args.repeats)
    r["scenario"] = str(args.scenario)
    r["overrides"] = list(args.overrides)
    if args.json:
        json.dump(r, sys.stdout, indent=2, sort_keys=True)
        print()
        return 0
    print(f"stack {r['stack_wall_s']:.2f} s, bare plant "
          f"{r['plant_wall_s']:.2f} s for {r['duration_s']:g} s simulated: "
          f"overhead ratio {r['overhead_ratio']:.2f}, real-time factor "
          f"{r['real_time_factor']:.2f}")
    for name, part in r["systems"].items():
        print(f"  {100 * part['share']:5.1f}%  {name}")
    return 0
