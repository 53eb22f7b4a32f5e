"""Sec. 2.5 on the fixed-base leg stand through the SEA chain: chirp
tracking (Fig. 2.13), velocity estimates (Fig. 2.14), impedance
identification (Fig. 2.15) and the impedance loop's stability (Sec.
2.4.3)."""

import numpy as np
import pytest

from thor_drake.actuation import impedance_analysis as ia
from thor_drake.actuation import leg_experiments as mut
from thor_drake.actuation.leg_stand import InverseDynamics, HANG_POSTURE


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
    per cent of the roll velocity amplitude).  The dissertation's 3x
    advantage of eq. 2.14 over the encoder derivative does not come out of
    this model: see docs/joint_space.md."""
    figures, _ = chirp
    roll = figures["roll"]
    amplitude = 0.2 * 2 * np.pi * 1.25
    assert roll["velocity_error_rms_sea_rad_s"] < 0.03 * amplitude
    assert roll["velocity_error_rms_encoder_rad_s"] < 0.03 * amplitude
