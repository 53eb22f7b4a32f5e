"""``thor-drake bench sim``: the output's shape, the bare plant and the
callback timers (no timing is asserted)."""

import json
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from thor_drake import bench as mut
from thor_drake import cli
from thor_drake.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
STAND_DOUBLE = REPO / "diagrams" / "stand_double.yaml"

KEYS = ("stack_wall_s", "plant_wall_s", "overhead_ratio",
        "overhead_s_per_s", "real_time_factor", "systems")


def test_bench_sim_json_shape(capsys):
    """Every key the benchmark promises, consistent with each other: the
    ratio is the median of the pairs, the shares of the systems (with the
    part outside Python callbacks) add up to the stack run."""
    code = cli.main(["bench", "sim", str(STAND_DOUBLE), "--duration", "0.05",
                     "--repeats", "2", "--set", "plant.contact_model=point",
                     "--json"])
    assert code == 0
    r = json.loads(capsys.readouterr().out)
    for key in KEYS:
        assert key in r, key
    assert r["contact_model"] == "point"
    assert r["overrides"] == ["plant.contact_model=point"]
    assert len(r["stack_wall_runs_s"]) == len(r["plant_wall_runs_s"]) == 2
    assert r["overhead_ratio"] == pytest.approx(np.median(
        np.array(r["stack_wall_runs_s"]) / np.array(r["plant_wall_runs_s"])))
    assert r["stack_wall_s"] == pytest.approx(
        np.median(r["stack_wall_runs_s"]))
    assert r["overhead_s_per_s"] == pytest.approx(
        (r["stack_wall_s"] - r["plant_wall_s"]) / 0.05)
    assert r["real_time_factor"] == pytest.approx(0.05 / r["stack_wall_s"])
    systems = r["systems"]
    for name in ("thor::state_estimator", "thor::wbc",
                 "thor::station::sensors"):
        assert systems[name]["calls"] > 0, name
        assert systems[name]["wall_s"] > 0, name
    assert sum(p["share"] for p in systems.values()) == pytest.approx(1.0)
    assert 0 < r["python_callback_share"] < 1


def test_bare_plant_is_the_scenario_plant():
    """The bare plant has the stack's plant settings and terrain, and its
    PD holds THOR up over a short run (the reference does not fall)."""
    s = load_scenario(STAND_DOUBLE)
    diagram, plant, robot, terrain = mut.build_bare_plant(s)
    assert plant.time_step() == s.plant.time_step
    from thor_drake.builder import build_diagram

    stack_plant = build_diagram(s).info.plant
    assert plant.num_positions() == stack_plant.num_positions()
    assert plant.num_collision_geometries() == \
        stack_plant.num_collision_geometries()
    assert plant.get_contact_model() == stack_plant.get_contact_model()
    wall, drop = mut.plant_trial(s, 0.3)
    assert abs(drop) < 0.02


class _Counter(LeafSystem):
    """A 1 kHz update that counts itself, and an output whose calc evaluates
    another system's Python output (a nested callback)."""

    def __init__(self):
        super().__init__()
        self.updates = 0
        self._in = self.DeclareVectorInputPort("u", 1)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1e-3, 0.0, self._update)

    def _update(self, context, ds):
        self.updates += 1
        ds.set_value(0, self._in.Eval(context))


class _Source(LeafSystem):
    def __init__(self):
        super().__init__()
        self.calcs = 0
        self.DeclareVectorOutputPort("y", 1, calc=self._calc)

    def _calc(self, context, output):
        self.calcs += 1
        output.SetFromVector([1.0])


def _counted_diagram():
    b = DiagramBuilder()
    src = b.AddSystem(_Source())
    src.set_name("source")
    cnt = b.AddSystem(_Counter())
    cnt.set_name("counter")
    b.Connect(src.get_output_port(), cnt.get_input_port())
    return b.Build(), src, cnt


def test_callback_timers_count_every_call_and_cost_nothing_off():
    """Inside ``instrument()`` every callback is counted (positional and
    keyword declarations alike); outside it LeafSystem is untouched."""
    originals = {n: getattr(LeafSystem, n) for n in mut.TIMED_DECLARATIONS}
    timers = mut.CallbackTimers()
    with timers.instrument():
        diagram, src, cnt = _counted_diagram()
    for name, fn in originals.items():
        assert getattr(LeafSystem, name) is fn, name
    sim = Simulator(diagram)
    sim.AdvanceTo(0.02)
    parts = {k.split("::")[-1]: v for k, v in timers.breakdown().items()}
    assert parts["counter"][1] == cnt.updates > 0
    assert parts["source"][1] == src.calcs > 0
    # Built outside the block: nothing is timed.
    timers.reset()
    diagram, src, cnt = _counted_diagram()
    Simulator(diagram).AdvanceTo(0.02)
    assert cnt.updates > 0 and timers.breakdown() == {}


@pytest.mark.parametrize("argv, key", [
    (["--duration", "-1"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--repeats", "0"], "--repeats"),
    (["--duration", "1e9"], "--duration"),
])
def test_bench_sim_bad_input(argv, key, capsys):
    code = cli.main(["bench", "sim", str(STAND_DOUBLE)] + argv)
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert err.startswith("thor-drake: error: ") and key in err
    assert len(err.strip().splitlines()) == 1


def test_bench_wbc_raw_quadprog_reference():
    """bench wbc also reports quadprog.solve_qp alone on the prebuilt
    arrays, and the tick's ratio to it (figures present and consistent;
    no timing asserted)."""
    from thor_drake.control.commands import run_bench_wbc

    r = run_bench_wbc(solver="quadprog", ticks=12)
    assert r["failures"] == 0
    assert r["raw_quadprog_ms_median"] > 0
    assert r["tick_ratio_to_raw_quadprog"] == pytest.approx(
        r["tick_ms_median"] / r["raw_quadprog_ms_median"])
    assert r["solve_ratio_to_raw_quadprog"] == pytest.approx(
        r["solve_ms_median"] / r["raw_quadprog_ms_median"])
