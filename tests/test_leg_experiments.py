"""Sec. 2.5 on the fixed-base leg stand through the SEA chain: chirp
tracking (Fig. 2.13), velocity estimates (Fig. 2.14), impedance
identification (Fig. 2.15) and the impedance loop's stability (Sec.
2.4.3)."""

import dataclasses

import numpy as np
import pytest

from thor_drake.actuation import impedance_analysis as ia
from thor_drake.actuation import leg_experiments as mut
from thor_drake.actuation.leg_stand import InverseDynamics, HANG_POSTURE
from thor_drake.actuation.sea_chain import SeaActuation


@pytest.fixture(scope="module")
def chirp():
    return mut.hip_chirp()


def test_chirp_reference_matches_its_analytic_derivatives():
    dt = 1e-6
    for t in (0.5, 2.0, 5.5):
        q0, v0, a0 = mut.chirp_trajectory(t)
        q1, v1, _ = mut.chirp_trajectory(t + dt)
        qm, vm, _ = mut.chirp_trajectory(t - dt)
        np.testing.assert_allclose((q1 - qm) / (2 * dt), v0, atol=1e-6)
        np.testing.assert_allclose((v1 - vm) / (2 * dt), a0, atol=1e-4)


def test_mass_error_model_differs_by_ten_percent():
    """The feedforward model's leg is 10% heavier: its gravity torque is
    1.1x the simulated model's at any posture."""
    q = HANG_POSTURE + 0.2
    np.testing.assert_allclose(InverseDynamics(1.1).gravity(q),
                               1.1 * InverseDynamics(1.0).gravity(q),
                               rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_chirp_tracking_with_feedforward(chirp):
    """Fig. 2.13: low-gain impedance with inverse-dynamics feedforward on a
    10%-off model tracks the chirp, and the feedforward carries most of the
    torque: within 20% RMS of the measured load-cell torque on both axes."""
    figures, _ = chirp
    for axis in ("yaw", "roll"):
        f = figures[axis]
        assert f["position_error_rms_rad"] < 0.01
        assert f["torque_error_rms_nm"] < 0.2 * f["torque_measured_rms_nm"]


@pytest.mark.slow
def test_impedance_identification_recovers_commanded_gains():
    """Fig. 2.15: with gravity-only feedforward and the hip moved by an
    external torque, the stiffness and damping regressed from the load-cell
    torques match the commanded ones within 10% (friction on)."""
    out = mut.impedance_identification(duration=6.0)
    for key in ("stiffness", "damping"):
        np.testing.assert_allclose(out[f"{key}_identified"],
                                   out[f"{key}_commanded"], rtol=0.10)
    runs = out["runs"]
    # Yaw stiffness one tenth of roll; the damping run has zero stiffness.
    assert out["stiffness_commanded"][0] == pytest.approx(
        0.1 * out["stiffness_commanded"][1])
    assert runs["damping"]["stiffness_commanded"] == [0.0, 0.0]
    np.testing.assert_allclose(runs["damping"]["stiffness_identified"], 0.0,
                               atol=1.0)


def test_linearized_loop_is_stable_at_the_sec_2_5_gains():
    base_k = mut._gains(200.0, 400.0, mut.HOLD_STIFFNESS)
    base_b = mut._gains(10.0, 20.0, mut.HOLD_DAMPING)
    assert ia.spectral_radius(stiffness=base_k, damping=base_b) < 1.0
    # ...and the same loop with no joint damping at all goes unstable:
    # the outer loop relies on the inner loop (Sec. 2.4.3).
    assert ia.spectral_radius(stiffness=base_k,
                              damping=np.zeros(12)) > 1.0


def test_linearized_loop_matches_the_joint_impedance_at_dc():
    """The closed loop's static compliance from external torque to joint
    position is the inverse of K plus the gravity stiffness."""
    k = mut._gains(200.0, 400.0, mut.HOLD_STIFFNESS)
    b = mut._gains(10.0, 20.0, mut.HOLD_DAMPING)
    d, h = ia.build_impedance_loop(stiffness=k, damping=b)
    lin = ia.without_bookkeeping(ia.linearize_loop(d, h))
    n = lin.A.shape[0]
    dc = lin.C @ np.linalg.solve(np.eye(n) - lin.A, lin.B) + lin.D
    _, G, _ = ia.leg_load()
    expected = np.linalg.inv(np.diag(k) + G)
    np.testing.assert_allclose(dc[:12, :], expected, rtol=0.02,
                               atol=1e-6)


@pytest.mark.slow
def test_highest_stable_hip_roll_stiffness_confirmed_by_simulation():
    """Sec. 2.4.3: the linear analysis finds the highest stable roll
    stiffness; the nonlinear simulation decays at 0.8x and grows at 1.25x."""
    out = mut.hip_roll_stability()
    assert out["hip_roll_max_stable_stiffness_nm_rad"] > 400.0
    assert out["oscillation_0.8x"]["growth"] < 1.0
    assert out["oscillation_1.25x"]["growth"] > 2.0


@pytest.mark.slow
def test_velocity_estimates_track_the_true_velocity(chirp):
    """Fig. 2.14: both estimates follow the true velocity (RMS error a few
    per cent of the roll velocity amplitude)."""
    figures, _ = chirp
    roll = figures["roll"]
    amplitude = 0.2 * 2 * np.pi * 1.25
    assert roll["velocity_error_rms_sea_rad_s"] < 0.03 * amplitude
    assert roll["velocity_error_rms_encoder_rad_s"] < 0.03 * amplitude


def _perfect_sensors():
    base = SeaActuation()
    return dataclasses.replace(base, encoder_bits=32, sea=dataclasses.replace(
        base.sea, noise_enabled=False, quantization_enabled=False))


def test_perfect_sensors_give_d_of_s_of_the_joint_angle():
    """With noise and quantization off, the encoder-derivative estimate is
    exactly the estimator's D(s) of the joint angle two ticks late, and
    eq. 2.14 is D(s) of the angle one tick late up to its small kinematic
    error (filtering in actuator space, J^-1 at the encoder angle): the
    delays the Fig. 2.14 decomposition rests on."""
    figures, _ = mut.hip_chirp(duration=1.5, actuation=_perfect_sensors())
    for axis in ("yaw", "roll"):
        v = figures[axis]["velocity_estimates"]
        assert v["noise_rms"]["encoder"] < 1e-5
        assert v["noise_rms"]["sea"] < 0.2 * v["lag_rms"]["sea"]
        assert v["noise_rms_predicted"]["sea"] == 0.0


@pytest.mark.slow
def test_velocity_estimate_noise_matches_the_sensor_resolutions(chirp):
    """Fig. 2.14 decomposed: the noise on each estimate (its deviation from
    a perfect sensor read through the same D(s)) is what the sensor
    specifications predict, within 10%: 15-bit joint encoder quantization
    for the encoder derivative; 2 N RMS load-cell noise plus the 12-bit ADC
    step (and the motor encoder's count) through 1/k_S and J^-1 for eq.
    2.14."""
    figures, _ = chirp
    for axis in ("yaw", "roll"):
        v = figures[axis]["velocity_estimates"]
        for path in ("sea", "encoder"):
            np.testing.assert_allclose(v["noise_rms"][path],
                                       v["noise_rms_predicted"][path],
                                       rtol=0.10, err_msg=f"{axis} {path}")
        # Noise and lag are independent: the errors add in quadrature.
        for path in ("sea", "encoder"):
            np.testing.assert_allclose(
                v["error_rms"][path],
                np.hypot(v["lag_rms"][path], v["noise_rms"][path]),
                rtol=0.05, err_msg=f"{axis} {path}")


@pytest.mark.slow
def test_eq_2_14_beats_the_encoder_at_the_sensor_resolution_limit():
    """Sec. 2.5.2's argument for eq. 2.14 is resolution: with the load
    cells at their 12-bit ADC step (no added noise), the eq. 2.14 noise on
    the hip roll is about a third of the 15-bit encoder derivative's, as
    the resolutions predict (within 10%)."""
    base = SeaActuation()
    act = dataclasses.replace(base, sea=dataclasses.replace(
        base.sea, noise_enabled=False))
    figures, _ = mut.hip_chirp(actuation=act)
    v = figures["roll"]["velocity_estimates"]
    predicted = (v["noise_rms_predicted"]["encoder"] /
                 v["noise_rms_predicted"]["sea"])
    assert predicted > 2.5
    np.testing.assert_allclose(v["noise_ratio"], predicted, rtol=0.10)


def test_velocity_figures_need_logs_at_the_estimator_rate():
    t = np.arange(5) * 2.5e-3
    logs = {"state": (t, np.zeros((24, 5))),
            "velocity_sea": (t, np.zeros((12, 5))),
            "velocity_encoder": (t, np.zeros((12, 5)))}
    with pytest.raises(ValueError, match="estimator period"):
        mut.velocity_estimate_figures(logs, SeaActuation())


