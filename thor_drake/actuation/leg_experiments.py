"""The joint-space experiments of Sec. 2.5 on the fixed-base leg stand.

- :func:`hip_chirp` (Sec. 2.5.2, Figs. 2.13 and 2.14): the hip yaw-roll
  chirp q_d(t) = 1/5 [sin(5 pi/12 t^2), sin(5 pi/24 t^2)] rad over 6 s
  with inverse-dynamics feedforward on a controller model whose leg mass is
  10% off; yaw k = 200, b = 10; roll k = 400, b = 20.
- :func:`impedance_identification` (Fig. 2.15): zero feedforward except
  gravity, the joint moved slowly by an external torque, the measured joint
  torque (load cells through J^T) regressed on displacement and velocity.

Both return plain dicts of figures (and the logs for plotting).
"""

import numpy as np
import scipy.signal

from thor_drake import conventions as cv
from thor_drake.actuation.leg_stand import (
    HANG_POSTURE, LegReferenceSpec, build_leg_stand, simulate_leg_stand)

N = len(cv.LEG_JOINTS)
YAW = cv.LEG_JOINTS.index("l_hip_yaw")
ROLL = cv.LEG_JOINTS.index("l_hip_roll")
#: Holding gains of the joints not under test (assumption: moderate).
HOLD_STIFFNESS = 300.0
HOLD_DAMPING = 5.0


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
    """Runs the Sec. 2.5.2 chirp.  Returns figures per axis and the logs."""
    spec = LegReferenceSpec(
        trajectory=chirp_trajectory,
        stiffness=_gains(200.0, 400.0, HOLD_STIFFNESS),   # Sec. 2.5.2
        damping=_gains(10.0, 20.0, HOLD_DAMPING),         # Sec. 2.5.2
        feedforward="inverse_dynamics",
        model_mass_scale=1.0 + mass_error)
    stand = build_leg_stand(spec, actuation=actuation)
    logs = simulate_leg_stand(stand, duration, seed=seed)
    t, x = logs["state"]
    q, v = x[:N], x[N:]
    _, q_ref = logs["reference"]
    _, ff = logs["feedforward"]
    _, tau = logs["torque_measured"]
    _, v_sea = logs["velocity_sea"]
    _, v_enc = logs["velocity_encoder"]
    # The reference is held 2 ms on the bus; compare at the same samples
    # after the start-up transient.
    keep = t > 0.25
    out = {"duration_s": duration, "controller_mass_error": mass_error}
    for name, i in (("yaw", YAW), ("roll", ROLL)):
        tau_rms = _rms(tau[i, keep])
        out[name] = {
            "position_error_rms_rad": _rms(q_ref[i, keep] - q[i, keep]),
            "torque_error_rms_nm": _rms(ff[i, keep] - tau[i, keep]),
            "torque_measured_rms_nm": tau_rms,
            "feedforward_share": 1.0 - _rms(ff[i, keep] - tau[i, keep]) /
            tau_rms,
            "velocity_error_rms_sea_rad_s": _rms(v_sea[i, keep] -
                                                 v[i, keep]),
            "velocity_error_rms_encoder_rad_s": _rms(v_enc[i, keep] -
                                                     v[i, keep]),
        }
    return out, logs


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
