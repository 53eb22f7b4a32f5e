"""Stand behaviour, scenarios and the Chapter 3 system tests."""

from pathlib import Path

import numpy as np
import pytest

from thor_drake import model
from thor_drake.control import stand as mut
from thor_drake.control import tasks
from thor_drake.control.controller import WholeBodyQp
from thor_drake.control.wbc import ControllerModel
from thor_drake.errors import ThorInputError
from thor_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


@pytest.fixture(scope="module")
def cm():
    return ControllerModel()


def behavior(cm, **kw):
    q = model.nominal_joint_positions()
    feet, R = mut.initial_foot_poses(cm, q)
    return mut.StandBehavior(config=mut.StandConfig(**kw), foot_poses=feet,
                             pelvis_R=R, q_reference=q), feet


def test_min_jerk_endpoints_and_derivatives():
    p0, p1 = np.array([0.0, 1.0]), np.array([2.0, -1.0])
    p, v, a = tasks.min_jerk(1.0, 1.0, 3.0, p0, p1)
    np.testing.assert_allclose(p, p0)
    np.testing.assert_allclose(v, 0)
    np.testing.assert_allclose(a, 0, atol=1e-12)
    p, v, a = tasks.min_jerk(3.0, 1.0, 3.0, p0, p1)
    np.testing.assert_allclose(p, p1)
    np.testing.assert_allclose(v, 0, atol=1e-12)
    # Midpoint: half way, peak velocity 15/8 d / T.
    p, v, a = tasks.min_jerk(2.0, 1.0, 3.0, p0, p1)
    np.testing.assert_allclose(p, 0.5 * (p0 + p1))
    np.testing.assert_allclose(v, 15 / 8 * (p1 - p0) / 2.0)
    # Derivatives match finite differences.
    h = 1e-6
    for t in (1.3, 2.2, 2.9):
        pp = tasks.min_jerk(t + h, 1.0, 3.0, p0, p1)
        pm = tasks.min_jerk(t - h, 1.0, 3.0, p0, p1)
        pc = tasks.min_jerk(t, 1.0, 3.0, p0, p1)
        np.testing.assert_allclose((pp[0] - pm[0]) / (2 * h), pc[1],
                                   atol=1e-7)
        np.testing.assert_allclose((pp[1] - pm[1]) / (2 * h), pc[2],
                                   atol=1e-6)


def test_rotation_error_and_cartesian_pd():
    from pydrake.math import RollPitchYaw, RotationMatrix

    w = np.array([0.1, -0.2, 0.3])
    R = RollPitchYaw(0.2, 0.1, -0.4).ToRotationMatrix().matrix()
    from thor_drake.estimation.state_estimator import _exp_so3
    np.testing.assert_allclose(tasks.rotation_error(_exp_so3(w) @ R, R), w,
                               atol=1e-12)
    a = tasks.cartesian_pd([1, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 0],
                           [0, 1, 0], [10, 10, 10], [2, 2, 2])
    np.testing.assert_allclose(a, [10, -2, 1])
    assert RotationMatrix(R).IsValid()


def test_double_support_references(cm):
    beh, feet = behavior(cm)
    r = beh.references(5.0)
    centre = 0.5 * (mut.sole_center(*feet[0]) + mut.sole_center(*feet[1]))
    np.testing.assert_allclose(r.dcm[:2], centre[:2])
    assert r.dcm[2] == pytest.approx(0.80)
    np.testing.assert_allclose(r.support, [1, 1])
    assert r.omega == pytest.approx(np.sqrt(9.81 / 0.80))


def test_single_support_schedule(cm):
    beh, feet = behavior(cm, mode="single")
    s = mut.StandConfig()
    right = mut.sole_center(*feet[1])
    r = beh.references(s.shift_end_s)
    np.testing.assert_allclose(r.dcm[:2], right[:2], atol=1e-12)
    np.testing.assert_allclose(r.dcm_dot, 0, atol=1e-12)
    # Unloading ramp, then swing.
    mid = 0.5 * (s.unload_start_s + s.unload_end_s)
    np.testing.assert_allclose(beh.support(mid), [0.5, 1.0])
    np.testing.assert_allclose(beh.support(s.unload_end_s), [0.0, 1.0])
    np.testing.assert_allclose(beh.support(0.1), [1.0, 1.0])
    r = beh.references(s.lift_end_s)
    np.testing.assert_allclose(r.foot_p[0], feet[0][1] + [0, 0, 0.05])
    np.testing.assert_allclose(r.foot_v[0], 0, atol=1e-12)
    np.testing.assert_allclose(r.foot_p[1], feet[1][1])


def test_scenarios_load():
    for name in ("stand_double.yaml", "stand_single.yaml"):
        s = load_scenario(DIAGRAMS / name)
        assert isinstance(s.controller, WholeBodyQp)
    s = load_scenario(DIAGRAMS / "stand_single.yaml")
    assert s.controller.behavior.mode == "single"
    assert s.push.force_n == [200.0, 0.0, 0.0] and s.push.duration_s == 0.1
    with pytest.raises(ThorInputError, match="solver"):
        load_scenario(DIAGRAMS / "stand_double.yaml",
                      overrides=["controller.solver=gurobi"])
    with pytest.raises(ThorInputError, match="mode"):
        load_scenario(DIAGRAMS / "stand_double.yaml",
                      overrides=["controller.behavior.mode=triple"])


def test_short_run_metrics_and_counted_nan_fallback(tmp_path):
    """0.6 s of stand_double with one NaN estimate at 0.3 s: the fallback
    is counted in the metrics, torques stay finite (no setpoint rejected by
    the station), the robot stands; the push-response plot is written."""
    from thor_drake.control.plots import (plot_push_response,
                                          push_response_series)
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
        "controller.estimator.inject_nan_at_s=0.3",
        "metrics.settle_time_s=0.4"])
    result = run(scenario=s, duration=0.6)
    m = result.metrics
    series = push_response_series(result)
    assert series["dcm_true"].shape[0] == 3
    plot_push_response(series, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").stat().st_size > 10000
    assert m["qp_failures"] >= 1
    assert m["qp_status_counts"].get("2", 0) >= 1
    assert m["rejected_setpoints"] == 0
    assert not m["fell"]
    for key in ("qp_solve_ms_median", "qp_solve_ms_p99", "max_torque_ratio",
                "dcm_error_rms_m", "cop_margin_min_m"):
        assert key in m


def test_torque_limits_below_gravity_fallback_counted():
    """Limits at 2% of the effort limits: every tick falls back, finite
    torques (the station rejects no setpoint), counted.  (The applied
    torque includes the station's damping, so it is not bounded by the
    scaled limits.)"""
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
        "controller.torque_limit_scale=0.02", "metrics.settle_time_s=0.2"])
    m = run(scenario=s, duration=0.3).metrics
    assert m["qp_failures"] >= 0.9 * m["qp_ticks"]
    assert m["rejected_setpoints"] == 0
    assert np.isfinite(m["max_torque_ratio"])


@pytest.mark.slow
def test_stand_double_10s():
    """Sec. 3.5.1 double support: stands, steady DCM error < 5 mm (true
    state), measured CoP inside the support polygon."""
    from thor_drake.run import run

    m = run(scenario=load_scenario(DIAGRAMS / "stand_double.yaml"),
            duration=10.0).metrics
    assert not m["fell"]
    assert m["dcm_error_max_m"] < 0.005
    assert m["cop_margin_min_m"] > 0
    assert m["qp_failures"] == 0


@pytest.mark.slow
def test_stand_single_push_recovery():
    """Fig. 3.6: on the right foot, 200 N for 0.1 s on the torso's back at
    t = 5 s: recovers (DCM error < 1 cm within 2 s), CoP inside the foot."""
    from thor_drake.run import run

    result = run(scenario=load_scenario(DIAGRAMS / "stand_single.yaml"),
                 duration=7.5)
    m = result.metrics
    assert not m["fell"]
    # The left sole was lifted 5 cm and is still up (true state).
    plant = result.built.info.plant
    pc = result.built.plant_context(result.context)
    z = plant.GetFrameByName("l_sole_frame").CalcPoseInWorld(pc)
    assert abs(z.translation()[2] - 0.05) < 0.005
    assert m["dcm_error_push_max_m"] > 0.02          # the push did act
    assert m["dcm_recovery_time_s"] <= 2.0
    assert m["dcm_recovered"]
    assert m["cop_margin_min_m"] > 0
    assert m["qp_failures"] == 0
