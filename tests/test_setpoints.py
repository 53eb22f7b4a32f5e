"""Setpoint conditioning (Sec. 3.6.1): notch eq. 3.23, leaky integration
eq. 3.24."""

import numpy as np
import pytest
import scipy.signal

from thor_drake.control import setpoints as mut
from thor_drake.errors import ThorInputError

PERIOD = 1 / 150.0


def test_notch_matches_the_continuous_filter_and_nulls_20_hz():
    """The discrete notch equals eq. 3.23's H(s) at the notch (zero gain)
    and at low frequency (unity), and its -3 dB width is w_n / Q."""
    sos = mut.notch_sos(20.0, 10.0, PERIOD)
    w, h = scipy.signal.sosfreqz(sos, worN=[0.1, 20.0, 60.0], fs=150.0)
    assert abs(h[1]) < 1e-12
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-4)
    f = np.linspace(5, 40, 20001)
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=150.0)
    below = f[np.abs(h) < 1 / np.sqrt(2)]
    width = below.max() - below.min()
    # Bandwidth of the prewarped bilinear notch: close to 20/Q = 2 Hz.
    assert width == pytest.approx(2.0, rel=0.15)


def test_leaky_integrator_integrates_then_relaxes_to_the_estimate():
    """alpha = 0: v* integrates qdd exactly.  alpha = 75: with qdd = 0, v*
    relaxes to the estimate as exp(-alpha t) (eq. 3.24); with constant qdd
    and a steady estimate, v* settles at v_hat + qdd / alpha."""
    cfg = mut.SetpointConfig(notch_enabled=False)
    f = mut.SetpointFilter(period=PERIOD, alpha=np.array([0.0, 75.0, 75.0]),
                           config=cfg)
    st = f.initial_state(np.zeros(3), np.zeros(3), np.array([0, 1.0, 0]))
    qdd = np.array([2.0, 0.0, 3.0])
    for k in range(30):
        st = f.step(st, np.zeros(3), qdd, np.zeros(3), np.zeros(3))
    t = 30 * PERIOD
    assert st["v"][0] == pytest.approx(2.0 * t, rel=1e-12)
    assert st["v"][1] == pytest.approx(np.exp(-75 * t), rel=1e-9)
    assert st["v"][2] == pytest.approx(3.0 / 75.0, rel=1e-6)
    # Position: integrates v* for alpha = 0; stays bounded for alpha > 0.
    assert st["q"][0] == pytest.approx(2.0 * PERIOD ** 2 * 30 * 31 / 2,
                                       rel=1e-12)


def test_position_setpoint_does_not_drift_with_biased_accelerations():
    """A constant acceleration bias (model error) with the robot still:
    the lower-body setpoints stay bounded (alpha = 75), unlike alpha = 0."""
    f = mut.SetpointFilter(period=PERIOD, alpha=np.array([75.0, 0.0]),
                           config=mut.SetpointConfig())
    st = f.initial_state(np.zeros(2), np.zeros(2), np.zeros(2))
    for _ in range(1500):  # 10 s
        st = f.step(st, np.zeros(2), np.array([0.5, 0.5]), np.zeros(2),
                    np.zeros(2))
    assert abs(st["q"][0]) < 0.5 / 75 ** 2 * 1.01
    assert st["q"][1] > 20.0


def test_torque_passes_at_steady_state_and_starts_without_transient():
    f = mut.SetpointFilter(period=PERIOD, alpha=np.zeros(1),
                           config=mut.SetpointConfig())
    st = f.initial_state(np.array([42.0]), np.zeros(1), np.zeros(1))
    for _ in range(5):
        st = f.step(st, np.array([42.0]), np.zeros(1), np.zeros(1),
                    np.zeros(1))
        assert st["tau"][0] == pytest.approx(42.0, rel=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    (dict(notch_hz=80.0), "below Nyquist"),
    (dict(notch_q=0.0), "Q must be positive"),
])
def test_bad_notch(kwargs, message):
    with pytest.raises(ThorInputError, match=message):
        mut.SetpointFilter(period=PERIOD, alpha=np.zeros(1),
                           config=mut.SetpointConfig(**kwargs))


def test_conditioner_system_ports_and_update():
    sys = mut.SetpointConditioner(period=PERIOD)
    ctx = sys.CreateDefaultContext()
    sys.set_initial_state(ctx, tau0=np.ones(30), q0=np.zeros(30),
                          v0=np.zeros(30))
    for name, value in (("joint_torque_optimized", np.ones(30)),
                        ("joint_acceleration_optimized", np.ones(30)),
                        ("joint_position_estimated", np.zeros(30)),
                        ("joint_velocity_estimated", np.zeros(30))):
        sys.GetInputPort(name).FixValue(ctx, value)
    ds = sys.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(ds)
    v = sys.GetOutputPort("joint_velocity_desired").Eval(ctx)
    alpha = mut.default_alpha(mut.SetpointConfig())
    expected = np.where(alpha > 0, (1 - np.exp(-alpha * PERIOD)) /
                        np.where(alpha > 0, alpha, 1), PERIOD)
    np.testing.assert_allclose(v, expected, rtol=1e-12)
    np.testing.assert_allclose(
        sys.GetOutputPort("joint_torque_feedforward").Eval(ctx), 1.0,
        rtol=1e-12)
