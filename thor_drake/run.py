"""Run a scenario: simulate, compute metrics, optionally record Meshcat.

``run(scenario=..., record=..., metrics_path=...)`` is what ``thor-drake
run`` calls; tests import it directly.
"""

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from thor_drake.builder import build_diagram, set_initial_conditions
from thor_drake.io import check_writable, write_atomic, write_json
from thor_drake.scenario import Scenario
from thor_drake.station import quiet_drake_warnings

GRAVITY = 9.81


def make_meshcat():
    """A Meshcat bound to localhost only (Drake's default binds '*')."""
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = "localhost"
    return Meshcat(params)


def compute_metrics(built, root_context, wall_time_s: float) -> dict:
    """Metrics over the logged run (true state: a cheat, for metrics)."""
    s = built.scenario
    plant = built.info.plant
    contact = built.loggers["contact"].FindLog(root_context)
    t = contact.sample_times()
    data = contact.data()
    sim_time = root_context.get_time()
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(),
                               [built.info.robot_instance])
    weight = mass * GRAVITY
    ground = built.info.terrain.height_at(*s.initial.xy_m)
    pelvis_z = data[2] - ground if data.size else np.array([])
    fell_height = bool(np.any(pelvis_z < s.metrics.fall_pelvis_height_m))
    fell_contact = bool(np.any(data[1] > 0.5)) if data.size else False
    settled = t >= min(s.metrics.settle_time_s, 0.5 * sim_time)
    fz = data[0, settled] if data.size else np.array([])
    metrics = {
        "scenario_terrain": type(s.terrain).__name__,
        "sim_time_s": float(sim_time),
        "wall_time_s": float(wall_time_s),
        "real_time_factor": float(sim_time / wall_time_s)
        if wall_time_s > 0 else None,
        "fell": fell_height or fell_contact,
        "fell_reason": ("pelvis_low" if fell_height else
                        "non_foot_contact" if fell_contact else None),
        "total_mass_kg": float(mass),
        "contact_force_z_mean_n": float(np.mean(fz)) if fz.size else None,
        "contact_force_z_over_weight": float(np.mean(fz) / weight)
        if fz.size else None,
        "pelvis_height_min_m": float(np.min(pelvis_z)) if data.size else None,
        "pelvis_height_final_m": float(pelvis_z[-1]) if data.size else None,
        "rejected_setpoints": int(built.station.GetOutputPort(
            "rejected_setpoints").Eval(
                built.station.GetMyContextFromRoot(root_context))[0]),
    }
    from thor_drake.actuation.bus import bus_metrics
    from thor_drake.actuation.ratings import rating_metrics
    from thor_drake.control.stand import controller_metrics

    metrics.update(bus_metrics(built, root_context))
    metrics.update(rating_metrics(built, root_context))
    metrics.update(controller_metrics(built, root_context))
    torque = built.loggers["torque"].FindLog(root_context).data()
    if torque.size:
        limit = built.info.joint_map.effort
        metrics["max_torque_ratio"] = float(np.max(
            np.abs(torque) / limit[:, None]))
    return metrics


@dataclass
class RunResult:
    """What a run produced: the metrics and the simulated diagram."""
    metrics: dict
    built: object
    context: object


def run(*, scenario: Scenario, duration: float = None, record: str = None,
        metrics_path: str = None, realtime_rate: float = 0.0,
        graphviz: str = None) -> RunResult:
    """Simulates ``scenario``; returns its metrics and the diagram.

    Args:
        scenario: a loaded, validated Scenario.
        duration: overrides ``scenario.simulation_duration`` (s).
        record: path of a standalone Meshcat HTML recording to write.
        metrics_path: path of the metrics JSON to write.
        realtime_rate: Simulator target real-time rate (0 = as fast as
            possible).
        graphviz: path of the diagram's Graphviz (dot) description to
            write.

    Output files are written whole at the end, or not at all.
    """
    for path in (record, metrics_path, graphviz):
        if path is not None:
            check_writable(path)
    duration = scenario.simulation_duration if duration is None else duration
    if not np.isfinite(duration) or duration < 0:
        from thor_drake.errors import ThorInputError

        raise ThorInputError(f"duration must be >= 0, got {duration}")
    meshcat = make_meshcat() if record else None
    built = build_diagram(scenario, meshcat=meshcat)
    if graphviz is not None:
        write_atomic(graphviz, built.diagram.GetGraphvizString(max_depth=2))
    with quiet_drake_warnings():
        simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.diagram.SetRandomContext(context,
                                   RandomGenerator(scenario.random_seed))
    set_initial_conditions(built, context)
    simulator.set_target_realtime_rate(realtime_rate)
    simulator.Initialize()
    if meshcat is not None:
        meshcat.StartRecording(
            frames_per_second=1.0 / scenario.visualization.publish_period_s,
            set_visualizations_while_recording=True)
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    metrics = compute_metrics(built, context, wall)
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_atomic(record, meshcat.StaticHtml())
    if metrics_path is not None:
        write_json(metrics_path, metrics)
    return RunResult(metrics=metrics, built=built, context=context)
