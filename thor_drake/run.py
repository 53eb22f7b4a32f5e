"""Run a scenario: simulate, compute metrics, optionally record Meshcat.

``run(scenario=..., record=..., metrics_path=...)`` is what ``thor-drake
run`` calls; tests import it directly.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from thor_drake.builder import build_diagram, set_initial_conditions
from thor_drake.io import check_outputs, write_atomic, write_json
from thor_drake.metrics import (GRAVITY, advance, check_duration,
                                compute_metrics)
from thor_drake.scenario import Scenario
from thor_drake.station import quiet_drake_warnings

__all__ = ["GRAVITY", "RunResult", "compute_metrics", "make_meshcat", "run"]


def make_meshcat(*, quiet: bool = True):
    """A Meshcat bound to localhost only (Drake's default binds '*').

    Args:
        quiet: drop the "Meshcat listening for connections at ..." info
            line that Drake logs on construction (for file recordings,
            where no browser connects); warnings still show.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = "localhost"
    if not quiet:
        return Meshcat(params)
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        return Meshcat(params)
    finally:
        logger.setLevel(level)


@dataclass
class RunResult:
    """What a run produced: the metrics and the simulated diagram."""
    metrics: dict
    built: object
    context: object


def run(*, scenario: Scenario, duration: float = None, record: str = None,
        metrics_path: str = None, realtime_rate: float = 0.0,
        graphviz: str = None, graphviz_only: bool = False) -> RunResult:
    """Simulates ``scenario``; returns its metrics and the diagram.

    Args:
        scenario: a loaded, validated Scenario.
        duration: overrides ``scenario.simulation_duration`` (s): 0
            (build only) or at least ``metrics.settle_time_s`` plus one
            ``metrics.sample_period_s``, else ThorInputError.
        record: path of a standalone Meshcat HTML recording to write.
        metrics_path: path of the metrics JSON to write.
        realtime_rate: Simulator target real-time rate (0 = as fast as
            possible).
        graphviz: path of the diagram's Graphviz (dot) description to
            write.
        graphviz_only: write ``graphviz`` right after the diagram is
            built and return without simulating (``metrics`` and
            ``context`` of the result are None).

    Output files are written whole at the end, or not at all: a run that
    fails writes none of them.  Paths are checked before any work.
    """
    if graphviz_only:
        from thor_drake.errors import ThorInputError

        if graphviz is None:
            raise ThorInputError("--graphviz-only needs --graphviz OUT.dot")
        for option, path in (("--record", record),
                             ("--metrics", metrics_path)):
            if path is not None:
                raise ThorInputError(
                    f"--graphviz-only runs no simulation, so {option} "
                    "would not be written; drop one of them")
    check_outputs({"--record": record, "--metrics": metrics_path,
                   "--graphviz": graphviz})
    name = "simulation_duration" if duration is None else "duration"
    duration = scenario.simulation_duration if duration is None else duration
    if not np.isfinite(duration) or duration < 0:
        from thor_drake.errors import ThorInputError

        raise ThorInputError(f"duration must be >= 0, got {duration}")
    if not graphviz_only:
        from thor_drake.scenario import check_run_duration

        check_run_duration(scenario, duration, name=name)
        check_duration(scenario, duration, name=name)
    meshcat = make_meshcat() if record else None
    built = build_diagram(scenario, meshcat=meshcat)
    dot = None
    if graphviz is not None:
        dot = built.diagram.GetGraphvizString(max_depth=2)
    if graphviz_only:
        write_atomic(graphviz, dot)
        return RunResult(metrics=None, built=built, context=None)
    with quiet_drake_warnings():
        simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.diagram.SetRandomContext(context,
                                   RandomGenerator(scenario.random_seed))
    set_initial_conditions(built, context)
    simulator.set_target_realtime_rate(realtime_rate)
    if meshcat is not None:
        # Before Initialize, so that the t = 0 frame is recorded too.
        meshcat.StartRecording(
            frames_per_second=1.0 / scenario.visualization.publish_period_s,
            set_visualizations_while_recording=True)
    simulator.Initialize()
    start = time.perf_counter()
    stopped = advance(simulator, built, duration)
    wall = time.perf_counter() - start
    metrics = compute_metrics(built, context, wall)
    metrics["stopped_after_fall"] = stopped
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        from thor_drake.viz.recording import static_html

        write_atomic(record, static_html(meshcat))
    if metrics_path is not None:
        write_json(metrics_path, metrics)
    if dot is not None:
        write_atomic(graphviz, dot)
    return RunResult(metrics=metrics, built=built, context=context)
