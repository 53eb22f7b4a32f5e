"""Joint-space layer: impedance law (eqs. 2.20, 2.21, 3.25, 3.26), setpoint
sanitising, joint state estimation (eqs. 2.11-2.14)."""

import numpy as np
import pytest

from thor_drake.actuation import joint_space as mut
from thor_drake.actuation.mechanisms import make_leg_actuation
from thor_drake.errors import ThorInputError
from thor_drake.model import joint_limits

GEOM = make_leg_actuation()
LO, HI = joint_limits()


def _random_state(rng):
    q = LO + (HI - LO) * rng.uniform(0.2, 0.8, 12)
    return q, rng.normal(0, 0.5, 12), rng.normal(0, 0.01, 12)


def _impedance(config, setpoints, q, v, ldot):
    sys = mut.JointImpedanceController(config)
    ctx = sys.CreateDefaultContext()
    for name, value in zip(mut.SETPOINTS, setpoints):
        sys.GetInputPort(name).FixValue(ctx, value)
    sys.GetInputPort("joint_position").FixValue(ctx, q)
    sys.GetInputPort("joint_velocity").FixValue(ctx, v)
    sys.GetInputPort("actuator_velocity").FixValue(ctx, ldot)
    ctx.SetDiscreteState(sys.EvalUniquePeriodicDiscreteUpdate(ctx))
    return sys, ctx, sys.GetOutputPort("force_desired").Eval(ctx)


@pytest.mark.parametrize("gamma", [1.0, 0.625])
def test_joint_damping_law_and_inverse_statics(gamma):
    """f_d = J^-T tau_d with tau_d = K (q_d - q) + B (gamma qdot_d - qdot)
    + tau_ff; the forces reproduce tau_d through J^T (eq. 2.3)."""
    rng = np.random.default_rng(1)
    q, v, ldot = _random_state(rng)
    q_d = np.clip(q + rng.normal(0, 0.05, 12), LO, HI)
    v_d, ff = rng.normal(0, 0.5, 12), rng.normal(0, 20, 12)
    k, b = rng.uniform(50, 500, 12), rng.uniform(1, 20, 12)
    _, _, f = _impedance(mut.JointImpedanceConfig(gamma=gamma),
                         (q_d, v_d, ff, k, b), q, v, ldot)
    tau_d = k * (q_d - q) + b * (gamma * v_d - v) + ff
    np.testing.assert_allclose(GEOM.jacobian(q).T @ f, tau_d, rtol=1e-10,
                               atol=1e-9)


def test_actuator_damping_law():
    """eq. 3.26: f_d = J^-T (K (q_d - q) + tau_ff) + b_l (gamma J qdot_d -
    ldot); the joint_damping input has no effect."""
    rng = np.random.default_rng(2)
    q, v, ldot = _random_state(rng)
    q_d, v_d, ff = q + 0.01, rng.normal(0, 0.5, 12), rng.normal(0, 20, 12)
    k = np.full(12, 300.0)
    cfg = mut.JointImpedanceConfig(damping="actuator", gamma=0.625)
    _, _, f1 = _impedance(cfg, (q_d, v_d, ff, k, np.full(12, 5.0)), q, v,
                          ldot)
    _, _, f2 = _impedance(cfg, (q_d, v_d, ff, k, np.full(12, 50.0)), q, v,
                          ldot)
    J = GEOM.jacobian(q)
    expected = np.linalg.solve(J.T, k * (q_d - q) + ff) + \
        10000.0 * (0.625 * J @ v_d - ldot)
    np.testing.assert_allclose(f1, expected, rtol=1e-10, atol=1e-8)
    np.testing.assert_array_equal(f1, f2)


def test_out_of_range_setpoints_are_clamped_and_nan_rejected():
    q = np.zeros(12)
    sys, ctx, _ = _impedance(mut.JointImpedanceConfig(),
                             (np.zeros(12),) * 3 + (np.full(12, 100.0),
                                                    np.ones(12)),
                             q, q, q)
    q_d = np.zeros(12)
    q_d[0] = 3.0           # far above hip yaw's 45 deg
    ff = np.zeros(12)
    ff[4] = np.nan
    k = np.full(12, 100.0)
    k[2] = -5.0            # negative stiffness is rejected too
    sys.GetInputPort("joint_position_desired").FixValue(ctx, q_d)
    sys.GetInputPort("joint_torque_feedforward").FixValue(ctx, ff)
    sys.GetInputPort("joint_stiffness").FixValue(ctx, k)
    ctx.SetDiscreteState(sys.EvalUniquePeriodicDiscreteUpdate(ctx))
    f = sys.GetOutputPort("force_desired").Eval(ctx)
    assert np.all(np.isfinite(f))
    assert sys.GetOutputPort("setpoints_clamped").Eval(ctx)[0] == 1
    assert sys.GetOutputPort("setpoints_rejected").Eval(ctx)[0] == 2
    tau = GEOM.jacobian(q).T @ f
    assert tau[0] == pytest.approx(100.0 * HI[0], rel=1e-9)
    assert tau[2] == pytest.approx(0.0, abs=1e-9)  # held k = 100, q_d = 0
    assert tau[4] == pytest.approx(0.0, abs=1e-9)  # held ff = 0


def test_bad_config():
    with pytest.raises(ThorInputError, match="gamma"):
        mut.JointImpedanceController(mut.JointImpedanceConfig(gamma=1.5))
    with pytest.raises(ThorInputError, match="damping"):
        mut.JointImpedanceController(mut.JointImpedanceConfig(damping="x"))
    with pytest.raises(ThorInputError, match="Nyquist"):
        mut.JointStateEstimator(mut.JointEstimatorConfig(
            derivative_corner_hz=1500.0))


def test_estimator_recovers_velocity_torque_and_length():
    """Sensor signals synthesised from a known motion: q(t) sinusoidal, the
    spring force varying, the motor where eqs. 2.1, 2.11 and 2.12 put it.
    The estimator's torque is J^T f exactly, its length l(q) (the offset C
    found at start-up), and its eq. 2.14 velocity matches qdot up to the
    phase lag of D(s) at 1 Hz."""
    est = mut.JointStateEstimator()
    ctx = est.CreateDefaultContext()
    cfg = mut.JointEstimatorConfig()
    screw = cfg.ball_screw_pitch / (2 * np.pi * cfg.pulley_ratio)
    C_true = np.linspace(-0.02, 0.02, 12)
    dt = 1.0 / cfg.rate_hz
    q_mid = 0.5 * (LO + HI)
    amp = 0.1 * (HI - LO)
    errs = []
    for k in range(4000):
        t = k * dt
        q = q_mid + amp * np.sin(2 * np.pi * t)
        qdot = amp * 2 * np.pi * np.cos(2 * np.pi * t)
        f = 300 * np.sin(2 * np.pi * 0.7 * t + np.arange(12))
        l_m = GEOM.lengths(q) + f / cfg.spring_stiffness     # (eqs. 2.1, 2.11)
        theta = (l_m - C_true) / screw                       # (eq. 2.12)
        est.GetInputPort("load_cell_force").FixValue(ctx, f)
        est.GetInputPort("motor_angle").FixValue(ctx, theta)
        est.GetInputPort("joint_position_measured").FixValue(ctx, q)
        ctx.SetDiscreteState(est.EvalUniquePeriodicDiscreteUpdate(ctx))
        if t > 1.0:
            v = est.GetOutputPort("joint_velocity_estimated").Eval(ctx)
            errs.append(v - qdot)
    np.testing.assert_allclose(
        est.GetOutputPort("joint_torque_estimated").Eval(ctx),
        GEOM.jacobian(q).T @ f, rtol=1e-10)
    np.testing.assert_allclose(
        est.GetOutputPort("actuator_length_estimated").Eval(ctx),
        GEOM.lengths(q), atol=1e-9)
    # D(s) at 1 Hz with a 50 Hz corner: |1 - D/s| ~ 1/50 of the amplitude.
    rms = np.sqrt(np.mean(np.square(errs), axis=0))
    assert np.all(rms < 0.03 * amp * 2 * np.pi / np.sqrt(2))


def test_systems_convert_to_autodiff():
    for sys in (mut.JointImpedanceController(), mut.JointStateEstimator()):
        ad = sys.ToAutoDiffXd()
        assert ad.num_input_ports() == sys.num_input_ports()
