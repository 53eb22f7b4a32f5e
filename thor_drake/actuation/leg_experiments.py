"""The joint-space experiments of Sec. 2.5 on the fixed-base leg stand.

- :func:`hip_chirp` (Sec. 2.5.2, Figs. 2.13 and 2.14): the hip yaw-roll
  chirp q_d(t) = 1/5 [sin(5 pi/12 t^2), sin(5 pi/24 t^2)] rad over 6 s
  with inverse-dynamics feedforward on a controller model whose leg mass is
  10% off; yaw k = 200, b = 10; roll k = 400, b = 20.
- :func:`velocity_estimate_figures` (Fig. 2.14): the chirp's two joint
  velocity estimates split into the D(s) lag they share and the sensor
  noise each carries, with the noise predicted from the sensor
  resolutions.
- :func:`impedance_identification` (Fig. 2.15): zero feedforward except
  gravity, the joint moved slowly by an external torque, the measured joint
  torque (load cells through J^T) regressed on displacement and velocity.

Both return plain dicts of figures (and the logs for plotting).
"""

import numpy as np
import scipy.signal

from thor_drake import conventions as cv
from thor_drake.actuation.joint_space import derivative_filter
from thor_drake.actuation.leg_stand import (
    HANG_POSTURE, LegReferenceSpec, build_leg_stand, simulate_leg_stand)
from thor_drake.actuation.mechanisms import make_leg_actuation
from thor_drake.actuation.sea_chain import SeaActuation

N = len(cv.LEG_JOINTS)
YAW = cv.LEG_JOINTS.index("l_hip_yaw")
ROLL = cv.LEG_JOINTS.index("l_hip_roll")
#: Holding gains of the joints not under test (assumption: moderate).
HOLD_STIFFNESS = 300.0
HOLD_DAMPING = 5.0
#: Ticks between the joint angle and the sensor sample each velocity
#: estimate differentiates (see :func:`velocity_estimate_figures`).
SENSOR_AGE_TICKS = {"sea": 1, "encoder": 2}


def chirp_trajectory(t):
    """Sec. 2.5.2: q_d = 1/5 [sin(5 pi/12 t^2), sin(5 pi/24 t^2)] on the left
    hip yaw and roll, with the analytic velocity and acceleration; the
    other joints hold HANG_POSTURE."""
    q, v, a = HANG_POSTURE.copy(), np.zeros(N), np.zeros(N)
    for index, c in ((YAW, 5 * np.pi / 12), (ROLL, 5 * np.pi / 24)):
        phase = c * t * t
        q[index] += 0.2 * np.sin(phase)
        v[index] = 0.2 * 2 * c * t * np.cos(phase)
        a[index] = 0.2 * (2 * c * np.cos(phase) -
                          4 * c * c * t * t * np.sin(phase))
    return q, v, a


def _gains(yaw, roll, hold):
    g = np.full(N, hold)
    g[YAW], g[ROLL] = yaw, roll
    return g


def _rms(x, axis=None):
    return float(np.sqrt(np.mean(np.square(x), axis=axis)))


def hip_chirp(*, duration=6.0, mass_error=0.10, actuation=None, seed=0):
    """Runs the Sec. 2.5.2 chirp.  Returns figures per axis and the logs.

    The loggers sample at the motor-controller rate (2 kHz), so the
    velocity estimates can be compared tick by tick with the true velocity
    passed through the same D(s) (:func:`velocity_estimate_figures`).
    """
    actuation = SeaActuation() if actuation is None else actuation
    spec = LegReferenceSpec(
        trajectory=chirp_trajectory,
        stiffness=_gains(200.0, 400.0, HOLD_STIFFNESS),   # Sec. 2.5.2
        damping=_gains(10.0, 20.0, HOLD_DAMPING),         # Sec. 2.5.2
        feedforward="inverse_dynamics",
        model_mass_scale=1.0 + mass_error)
    stand = build_leg_stand(spec, actuation=actuation,
                            log_period=1.0 / actuation.estimator.rate_hz)
    logs = simulate_leg_stand(stand, duration, seed=seed)
    t, x = logs["state"]
    q = x[:N]
    _, q_ref = logs["reference"]
    _, ff = logs["feedforward"]
    _, tau = logs["torque_measured"]
    # The reference is held 2 ms on the bus; compare at the same samples
    # after the start-up transient.
    keep = t > 0.25
    velocity = velocity_estimate_figures(logs, actuation, keep=keep)
    out = {"duration_s": duration, "controller_mass_error": mass_error}
    for name, i in (("yaw", YAW), ("roll", ROLL)):
        tau_rms = _rms(tau[i, keep])
        v = velocity[name]
        out[name] = {
            "position_error_rms_rad": _rms(q_ref[i, keep] - q[i, keep]),
            "torque_error_rms_nm": _rms(ff[i, keep] - tau[i, keep]),
            "torque_measured_rms_nm": tau_rms,
            "feedforward_share": 1.0 - _rms(ff[i, keep] - tau[i, keep]) /
            tau_rms,
            "velocity_error_rms_sea_rad_s": v["error_rms"]["sea"],
            "velocity_error_rms_encoder_rad_s": v["error_rms"]["encoder"],
            "velocity_estimates": v,
        }
    return out, logs


def velocity_estimate_figures(logs, actuation: SeaActuation, *, keep=None,
                              axes=(("yaw", YAW), ("roll", ROLL))) -> dict:
    """Fig. 2.14, decomposed: where each joint velocity estimate's error
    comes from.

    Both estimates are the output of the same derivative filter D(s)
    (Sec. 2.3.4, 50 Hz): eq. 2.14 differentiates the load cells and motor
    encoders, the other the 15-bit absolute joint encoder.  Each error
    against the true velocity is therefore the sum of

    - the *lag* of D(s) itself: the error of a perfect sensor read through
      the estimator's own discrete D.  The two paths see the joint at
      different ages: the load cells and motor encoders are read as the
      SEA bank left them at the previous tick (one tick), the absolute
      encoder's register was latched one tick before that (two ticks);
    - the *noise* of the sensors behind it: the estimate minus that ideal
      one.  For eq. 2.14 this also holds the small error of mapping the
      filtered actuator velocity through J^-1 at the encoder angle.

    The noise is also predicted from the sensor specifications.  The
    discrete D of white noise of RMS s has RMS g s with
    g = c sqrt(2 / (1 + a)) (y_k = a y_{k-1} + c (u_k - u_{k-1})), about
    w_c: D(s) caps the differentiator's gain at w_c but does not remove
    noise below Nyquist.  For the encoder s is its quantization,
    (2 pi / 2^bits) / sqrt(12); for eq. 2.14 it is the load-cell noise and
    ADC step, sqrt(sigma^2 + lsb^2 / 12) / k_S in actuator length (eq.
    2.13), plus the motor encoder's count, mapped through the RMS over the
    run of the row of J^-1 (eq. 2.14).

    Args:
        logs: :func:`~thor_drake.actuation.leg_stand.simulate_leg_stand`
            logs sampled at the estimator rate.
        actuation: the SEA chain config the logs were run with.
        keep: optional boolean mask of the samples to score.
        axes: (name, joint index) pairs to report.

    Returns:
        {axis: {"error_rms": {"sea", "encoder"}, "lag_rms",
        "noise_rms": {"sea", "encoder"}, "noise_rms_predicted": {"sea",
        "encoder"}, "ratio_vs_true", "noise_ratio", "ratio_bound_vs_true"}},
        with ``lag_rms`` per path too.  ``ratio_bound_vs_true`` is the
        encoder's error over eq. 2.14's lag: the largest ratio any estimate
        read through this D(s) at this age could reach, whatever its
        sensors.
    """
    t, x = logs["state"]
    est = actuation.estimator
    period = 1.0 / est.rate_hz
    dt = np.diff(t)
    if dt.size == 0 or not np.allclose(dt, period, rtol=1e-6):
        raise ValueError("velocity_estimate_figures needs logs sampled at "
                         f"the estimator period ({period} s)")
    keep = np.ones(t.size, bool) if keep is None else np.asarray(keep)
    q, v = x[:N], x[N:]
    _, v_sea = logs["velocity_sea"]
    _, v_enc = logs["velocity_encoder"]
    a, c = derivative_filter(est.derivative_corner_hz, period)
    # D(z) z^-ticks on the angle (from rest at the first sample).
    ideal = {path: scipy.signal.lfilter(
        np.r_[np.zeros(ticks), c, -c], [1.0, -a], q - q[:, :1], axis=1)
        for path, ticks in SENSOR_AGE_TICKS.items()}
    gain = c * np.sqrt(2.0 / (1.0 + a))
    sea = actuation.sea
    var_force = (sea.load_cell_noise_rms ** 2 if sea.noise_enabled else 0.0)
    var_motor = 0.0
    if sea.quantization_enabled:
        var_force += sea.load_cell_lsb ** 2 / 12.0
        # One motor-encoder count in ball-screw travel (eq. 2.12).
        count = sea.ball_screw_pitch / (sea.pulley_ratio *
                                        sea.encoder_counts_per_rev)
        var_motor = count ** 2 / 12.0
    sigma_length = np.sqrt(var_force / sea.spring_stiffness ** 2 +
                           var_motor)
    sigma_encoder = (2 * np.pi / 2 ** actuation.encoder_bits) / np.sqrt(12)
    geometry = make_leg_actuation()
    samples = np.flatnonzero(keep)[::20]
    jinv_sq = np.mean([np.square(np.linalg.inv(geometry.jacobian(q[:, k])))
                       for k in samples], axis=0).sum(axis=1)
    out = {}
    for name, i in axes:
        err_sea = _rms(v_sea[i, keep] - v[i, keep])
        err_enc = _rms(v_enc[i, keep] - v[i, keep])
        lag = {p: _rms(ideal[p][i, keep] - v[i, keep]) for p in ideal}
        noise_sea = _rms(v_sea[i, keep] - ideal["sea"][i, keep])
        noise_enc = _rms(v_enc[i, keep] - ideal["encoder"][i, keep])
        out[name] = {
            "error_rms": {"sea": err_sea, "encoder": err_enc},
            "lag_rms": lag,
            "noise_rms": {"sea": noise_sea, "encoder": noise_enc},
            "noise_rms_predicted": {
                "sea": float(gain * sigma_length * np.sqrt(jinv_sq[i])),
                "encoder": float(gain * sigma_encoder)},
            "ratio_vs_true": err_enc / err_sea,
            "noise_ratio": noise_enc / noise_sea,
            "ratio_bound_vs_true": err_enc / lag["sea"],
        }
    return out


def impedance_identification(*, roll_stiffness=400.0, roll_damping=20.0,
                             duration=8.0, actuation=None, seed=0):
    """Fig. 2.15: identified vs commanded stiffness and damping per axis.

    Two runs.  Stiffness run: yaw K = roll K / 10 (Sec. 2.5.2), damping
    chosen for stability (B = K / 20); damping run: K = 0, yaw B = roll B /
    10.  In both, the feedforward is gravity only (at the measured
    position) and a slow external torque (0.25 and 0.4 Hz on yaw and roll)
    moves the hip; the load-cell joint torque minus the feedforward is
    regressed on [q_d - q, -qdot] by least squares.
    """
    results = {}
    for mode in ("stiffness", "damping"):
        if mode == "stiffness":
            k = np.array([roll_stiffness / 10, roll_stiffness])
            b = k / 20.0
            amplitude = 0.15 * k                 # ~0.15 rad excursions
        else:
            k = np.zeros(2)
            b = np.array([roll_damping / 10, roll_damping])
            amplitude = 0.15 * b * 2 * np.pi * np.array([0.25, 0.4])
        freqs = np.array([0.25, 0.4])
        stiff = _gains(k[0], k[1], HOLD_STIFFNESS)
        damp = _gains(b[0], b[1], HOLD_DAMPING)
        spec = LegReferenceSpec(
            trajectory=lambda t: (HANG_POSTURE, np.zeros(N), np.zeros(N)),
            stiffness=stiff, damping=damp, feedforward="gravity")

        def external(t, amplitude=amplitude):
            tau = np.zeros(N)
            tau[YAW] = amplitude[0] * np.sin(2 * np.pi * freqs[0] * t)
            tau[ROLL] = amplitude[1] * np.sin(2 * np.pi * freqs[1] * t)
            return tau

        stand = build_leg_stand(spec, actuation=actuation,
                                external_torque=external)
        logs = simulate_leg_stand(stand, duration, seed=seed)
        t, x = logs["state"]
        _, tau = logs["torque_measured"]
        _, ff = logs["feedforward"]
        keep = t > 1.0
        identified_k, identified_b = [], []
        for axis, i in enumerate((YAW, ROLL)):
            e = HANG_POSTURE[i] - x[i, keep]
            qdot = x[N + i, keep]
            y = tau[i, keep] - ff[i, keep]
            if mode == "stiffness":
                A = np.column_stack([e, -qdot])
                coef = np.linalg.lstsq(A, y, rcond=None)[0]
                identified_k.append(float(coef[0]))
                identified_b.append(float(coef[1]))
            else:
                coef = np.linalg.lstsq(np.column_stack([-qdot, e]), y,
                                       rcond=None)[0]
                identified_b.append(float(coef[0]))
                identified_k.append(float(coef[1]))
        results[mode] = {
            "stiffness_commanded": k.tolist(),
            "stiffness_identified": identified_k,
            "damping_commanded": b.tolist(),
            "damping_identified": identified_b,
            "axes": ["l_hip_yaw", "l_hip_roll"],
        }
    # The headline figures: stiffness from the stiffness run, damping from
    # the zero-stiffness run (Fig. 2.15's two experiments).
    return {
        "axes": ["l_hip_yaw", "l_hip_roll"],
        "stiffness_commanded": results["stiffness"]["stiffness_commanded"],
        "stiffness_identified": results["stiffness"]["stiffness_identified"],
        "damping_commanded": results["damping"]["damping_commanded"],
        "damping_identified": results["damping"]["damping_identified"],
        "runs": results,
    }


def hip_roll_stability(*, damping=20.0, confirm=True, duration=1.5):
    """Sec. 2.4.3: the highest stable hip roll stiffness at the default
    force-loop gains (b = 20 N m s/rad, the other joints at the chirp and
    holding gains), from the linearized loop, and (``confirm``) nonlinear
    simulations of the fixed-base leg at 0.8x and 1.25x of it, started
    5 mrad off the setpoint.  Returns figures."""
    from thor_drake.actuation import impedance_analysis as ia
    from thor_drake.actuation.sea_chain import SeaActuation

    base_k = _gains(200.0, 400.0, HOLD_STIFFNESS)
    base_b = _gains(10.0, damping, HOLD_DAMPING)
    radius = ia.spectral_radius(stiffness=base_k, damping=base_b)
    k_max = ia.max_stable_stiffness("l_hip_roll", damping=damping,
                                    base_stiffness=base_k,
                                    base_damping=base_b, lo=400.0, hi=1e5)
    out = {"spectral_radius_at_sec_2_5_gains": radius,
           "hip_roll_damping_nms_rad": damping,
           "hip_roll_max_stable_stiffness_nm_rad": k_max}
    if confirm:
        for scale in (0.8, 1.25):
            k = base_k.copy()
            k[ROLL] = scale * k_max
            spec = LegReferenceSpec(
                trajectory=lambda t: (HANG_POSTURE, np.zeros(N), np.zeros(N)),
                stiffness=k, damping=base_b, feedforward="gravity")
            stand = build_leg_stand(spec, actuation=SeaActuation(
                sea=ia.linear_sea_config()))
            q0 = HANG_POSTURE.copy()
            q0[ROLL] += 0.005
            logs = simulate_leg_stand(stand, duration, q0=q0)
            t, x = logs["state"]
            # Oscillation amplitude: the detrended signal's spread in a
            # window after the initial transient and one at the end.
            early = (t > 0.05) & (t < 0.3)
            late = t > duration - 0.25
            a0 = float(np.std(scipy.signal.detrend(x[ROLL, early])))
            a1 = float(np.std(scipy.signal.detrend(x[ROLL, late])))
            out[f"oscillation_{scale:g}x"] = {
                "early_std_rad": a0, "late_std_rad": a1, "growth": a1 / a0}
    return out
