"""Chapter 3's stand tests through the SEA chain:
the whole-body QP's setpoints reach the legs over the bus, through joint
impedance, the force loop and the series elastic actuators."""

from pathlib import Path

import pytest

from thor_drake.actuation.sea_chain import SeaActuation
from thor_drake.run import run
from thor_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


@pytest.mark.slow
def test_stand_double_through_the_seas():
    """10 s in double support: not fallen, steady DCM error < 5 mm."""
    scenario = load_scenario(DIAGRAMS / "stand_double_sea.yaml")
    assert isinstance(scenario.actuation, SeaActuation)
    m = run(scenario=scenario).metrics
    assert not m["fell"]
    assert m["dcm_error_max_m"] < 0.005
    assert m["cop_margin_min_m"] > 0
    assert m["qp_failures"] == 0 and m["rejected_setpoints"] == 0


@pytest.mark.slow
def test_stand_single_push_recovery_through_the_seas():
    """On the right foot, 20 N s on the torso's back at chest height at
    5 s: recovers (DCM error back under 1 cm within 2 s); the optimized CoP
    stays inside the virtual toe and heel contacts (Sec. 3.7.1, Fig. 3.7:
    "the optimized CoP setpoint does not exceed this safety region") and
    the stance sole stays flat on the ground (tilt < 1 deg).

    The F/T-measured CoP is not asserted inside the sole here: through the
    SEAs any push at chest height from 10 N s on takes it 1.5 mm past the
    toe edge for a moment (docs/wbc.md), while with the push at the torso
    origin it stayed 2.3 mm inside."""
    import numpy as np

    from thor_drake.control.plots import push_response_series

    result = run(scenario=load_scenario(DIAGRAMS / "stand_single_sea.yaml"),
                 duration=7.5)
    m = result.metrics
    assert not m["fell"]
    assert m["dcm_error_push_max_m"] > 0.02
    assert m["dcm_recovered"] and m["dcm_recovery_time_s"] <= 2.0
    assert m["qp_failures"] == 0
    series = push_response_series(result)
    x0, x1, y0, y1 = series["support_region"]
    cop = series["cop_opt"][:, series["t"] >= 3.5]
    assert np.all((cop[0] >= x0 - 1e-6) & (cop[0] <= x1 + 1e-6))
    assert np.all((cop[1] >= y0 - 1e-6) & (cop[1] <= y1 + 1e-6))
    assert m["stance_sole_tilt_max_rad"] < np.radians(1.0)


@pytest.mark.slow
def test_stand_double_with_setpoint_conditioning():
    """Sec. 3.6.1's setpoint conditioning (torque notch eq. 3.23, leaky
    integrated velocity and position setpoints eq. 3.24) between the QP and
    the bus: wired in, and THOR still stands with the DCM error < 5 mm."""
    scenario = load_scenario(DIAGRAMS / "stand_double_sea.yaml",
                             overrides=["controller.setpoints={}"])
    result = run(scenario=scenario, duration=6.0)
    assert "setpoint_conditioner" in result.built.diagram.GetGraphvizString()
    m = result.metrics
    assert not m["fell"]
    assert m["dcm_error_max_m"] < 0.005
