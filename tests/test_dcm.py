"""Physics checks of the time-varying DCM planner and tracker (Ch. 4).

Oracles: scipy's DOP853 integration of the continuous equations
(eqs. 4.16, 4.17), the closed-form solution of eq. 4.2 for a piecewise
polynomial VRP, and a point-mass plant integrated exactly between
controller ticks.
"""

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import thor_drake.planning.dcm as mut
from thor_drake.planning.footsteps import (
    FootstepPlan, foot_point, sole_center, stance_center)

PLANS = Path(__file__).resolve().parents[1] / "diagrams" / "plans"
G = mut.GRAVITY


@pytest.fixture(scope="module")
def stairs():
    return FootstepPlan.load(PLANS / "fig4_5_stairs.yaml")


@pytest.fixture(scope="module")
def stairs_traj(stairs):
    return mut.plan_dcm(stairs)


def _one_step_residual(x, xdot, h):
    """|(x_{k+1} - x_k)/h - (xdot_k + xdot_{k+1})/2| per step."""
    r = (x[1:] - x[:-1]) / h - 0.5 * (xdot[1:] + xdot[:-1])
    return np.abs(r) if r.ndim == 1 else np.linalg.norm(r, axis=1)


# ---------------------------------------------------------------------------
# Plan building blocks
# ---------------------------------------------------------------------------
def test_ecmp_and_height_waypoints(stairs):
    """The eCMP reaches the new support foot's sole centre at the end of each
    double support, and the CoM height reaches 0.85 m above the support foot
    at the end of each single support (Sec. 4.5.1, 4.6)."""
    ecmp = mut.ecmp_plan(stairs)
    height = mut.com_height_plan(stairs)
    for ph in stairs.phases():
        p, pd, _ = ecmp.eval(ph.t_end)
        z, zd, zdd = height.eval(ph.t_end)
        assert np.allclose(pd, 0.0) and np.allclose(zd, 0.0)
        if ph.kind == "double" and ph.next_support != "both":
            np.testing.assert_allclose(
                p[0], sole_center(ph.foot_pose(ph.next_support)), atol=1e-12)
        if ph.kind == "single":
            support_z = ph.foot_pose(ph.support)[2]
            assert z[0, 0] == pytest.approx(support_z + 0.85, abs=1e-12)
            assert zdd[0, 0] == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------------------
# Physics consistency on the Fig. 4.5 plan
# ---------------------------------------------------------------------------
def test_dcm_satisfies_eq_4_10_at_discretisation_level(stairs):
    """The one-step residual of eq. 4.10 is zero in the MPC window (exact by
    eq. 4.18), O(dt^2) after it (RK2), and the junction gap is < 1 mm."""
    res = {}
    for dt in (0.005, 0.0025):
        traj = mut.plan_dcm(stairs, mut.DcmPlannerConfig(dt_s=dt))
        N = traj.mpc_steps
        a = traj.drift_rate[:, None]
        # Pointwise eq. 4.10 everywhere (xi_dot is reported consistently).
        np.testing.assert_allclose(traj.dcm_dot, a * (traj.dcm - traj.vrp),
                                   atol=1e-9)
        r = _one_step_residual(traj.dcm, traj.dcm_dot, traj.dt)
        assert r[:N].max() < 1e-9
        res[dt] = r[N + 1:].max()
        assert mut.consistency(traj)["junction_gap_m"] < 1e-3
    assert res[0.005] < 5e-4                   # m/s, vs |xi_dot| ~ 0.3 m/s
    assert 3.0 < res[0.005] / res[0.0025] < 5.0     # O(dt^2)


def _reverse_reference(plan, cfg):
    """Independent reverse-time integration (DOP853) of eqs. 4.16 + 4.17
    on the continuous eCMP/height functions, from omega_f = alpha(t_f) and
    xi_f = r_vrp(t_f)."""
    ecmp = mut.ecmp_plan(plan, cfg.toe_off_offset_m)
    height = mut.com_height_plan(plan)

    def alpha2(t):
        z, _, zdd = height.eval(t)
        return ((zdd[0, 0] + G) / (z[0, 0] - ecmp.eval(t)[0][0, 2]))

    def rhs(t, y):
        w = y[0]
        a2 = alpha2(t)
        wd = w * w - a2                               # (eq. 4.15)
        r = ecmp.eval(t)[0][0].copy()
        r[2] += G / a2                                # (eq. 4.11)
        return np.concatenate([[wd], (w - wd / w) * (y[1:] - r)])

    tf = plan.duration_s
    wf = math.sqrt(alpha2(tf))
    xif = ecmp.eval(tf)[0][0].copy()
    xif[2] += G / wf ** 2
    return scipy.integrate.solve_ivp(
        rhs, (tf, 0.0), np.concatenate([[wf], xif]), method="DOP853",
        rtol=1e-11, atol=1e-12, dense_output=True)


def test_independent_reverse_integration(stairs, stairs_traj):
    """An independent high-accuracy reverse-time integration reproduces
    omega and, outside the MPC window, the DCM within 1 mm."""
    sol = _reverse_reference(stairs, mut.DcmPlannerConfig())
    ref = sol.sol(stairs_traj.t).T
    N = stairs_traj.mpc_steps
    err_w = np.abs(stairs_traj.omega - ref[:, 0])
    err_xi = np.linalg.norm(stairs_traj.dcm[N + 1:] - ref[N + 1:, 1:], axis=1)
    assert err_w.max() < 1e-3
    assert err_xi.max() < 1e-3
    # The reverse plan alone matches everywhere, the MPC part does not (the
    # initial DCM is inconsistent with the reverse plan by > 1 cm).
    assert np.linalg.norm(stairs_traj.dcm_reverse - ref[:, 1:],
                          axis=1).max() < 1e-3
    assert np.linalg.norm(stairs_traj.dcm[0] - ref[0, 1:]) > 1e-2


def test_omega_satisfies_eq_4_15(stairs):
    """Finite differences of omega match omega^2 - alpha^2 (eq. 4.15) to
    O(dt^2), and omega^2 - omega_dot = alpha^2 on the grid."""
    res = {}
    for dt in (0.005, 0.0025):
        traj = mut.plan_dcm(stairs, mut.DcmPlannerConfig(dt_s=dt))
        wdot = traj.omega ** 2 - traj.alpha ** 2
        np.testing.assert_allclose(traj.omega_dot, wdot, atol=1e-12)
        np.testing.assert_allclose(traj.omega ** 2 - traj.omega_dot,
                                   traj.alpha ** 2, rtol=1e-12)
        res[dt] = _one_step_residual(traj.omega, wdot, traj.dt).max()
    assert res[0.005] < 2e-3                    # rad/s^2, vs |wdot| ~ 2
    assert 3.0 < res[0.005] / res[0.0025] < 5.0
    # omega_f = alpha(t_f) and omega stays within the alpha envelope.
    assert traj.omega[-1] == pytest.approx(traj.alpha[-1], rel=1e-14)


def test_forward_com_height_tracks_nominal(stairs_traj):
    """Forward integration of eq. 4.7 keeps the CoM height within 1 cm of
    the nominal quintic height plan."""
    err = np.abs(stairs_traj.com[:, 2] - stairs_traj.com_height_nominal[:, 0])
    assert err.max() < 0.01
    # The DCM ends at xi_f, above the final stance centre at the VRP height.
    np.testing.assert_allclose(stairs_traj.dcm[-1], stairs_traj.vrp[-1])
    np.testing.assert_allclose(stairs_traj.dcm[-1, :2],
                               stairs_traj.ecmp[-1, :2])


@pytest.mark.parametrize("offset", [(0, 0, 0), (0.03, -0.02, 0.01)])
def test_mpc_starts_at_given_dcm_and_meets_plan(stairs, offset):
    """The MPC output starts at the given DCM (even 3.7 cm off the plan) and
    meets the reverse-time plan by the end of its 0.5 s window (< 1 mm)."""
    base = mut.plan_dcm(stairs, mut.DcmPlannerConfig(mpc_window_s=0.0))
    xi0 = stairs.initial_com_position() + np.array(offset)
    traj = mut.plan_dcm(stairs, initial_dcm=xi0)
    N = traj.mpc_steps
    assert N == 100
    np.testing.assert_allclose(traj.dcm[0], xi0, atol=1e-12)
    np.testing.assert_allclose(traj.dcm_reverse, base.dcm_reverse)
    assert np.linalg.norm(traj.dcm[0] - traj.dcm_reverse[0]) > 0.01
    assert np.linalg.norm(traj.dcm[N] - traj.dcm_reverse[N]) < 1e-3
    assert np.linalg.norm(traj.dcm_dot[N] - traj.dcm_dot_reverse[N]) < 1e-2
    # Negative check: without the MPC the reference does not start there.
    assert np.linalg.norm(base.dcm[0] - xi0) > 0.01


def test_mpc_matches_dense_least_squares():
    """The structured Cholesky MPC equals a dense least-squares solution of
    eq. 4.19 built from the block matrices of Sec. 4.5.3 (x axis)."""
    rng = np.random.default_rng(0)
    N, dt = 30, 0.01
    w = 3.3 + 0.2 * rng.random(N + 1)
    wd = 0.5 * rng.standard_normal(N + 1)
    yref, xref, xdref = (rng.standard_normal((N + 1, 3)) for _ in range(3))
    xi0, xid0 = rng.standard_normal(3), rng.standard_normal(3)
    q, r, f = 2.0, 1e-3, 1e4
    xi, xid, y = mut.dcm_mpc(xi0, xid0, w, wd, yref, xref, xdref, dt,
                             q=q, r=r, f=f)
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([dt * dt / 2, dt])
    C = [np.array([1.0, -w[k] / (w[k] ** 2 - wd[k])]) for k in range(N + 1)]
    Phi0 = np.vstack([np.linalg.matrix_power(A, k) for k in range(1, N + 1)])
    Phiu = np.zeros((2 * N, N))
    for i in range(N):
        for j in range(i + 1):
            Phiu[2 * i:2 * i + 2, j] = np.linalg.matrix_power(A, i - j) @ B
    Cb = scipy.linalg.block_diag(*[C[k][None, :] for k in range(1, N + 1)])
    for ax in range(3):
        x0 = np.array([xi0[ax], xid0[ax]])
        vxs = np.column_stack([xref[1:, ax], xdref[1:, ax]]).ravel()
        Fm = np.zeros((2 * N, 2 * N))
        Fm[-2:, -2:] = f * np.eye(2)
        Py0, Pyu = Cb @ Phi0, Cb @ Phiu
        Au = q * Pyu.T @ Pyu + Phiu.T @ Fm @ Phiu + r * np.eye(N)
        bu = (-q * Pyu.T @ (Py0 @ x0 - yref[1:, ax])
              - Phiu.T @ Fm @ (Phi0 @ x0 - vxs))
        u = np.linalg.solve(Au, bu)
        states = (Phi0 @ x0 + Phiu @ u).reshape(N, 2)
        np.testing.assert_allclose(xi[1:, ax], states[:, 0], atol=1e-9)
        np.testing.assert_allclose(xid[1:, ax], states[:, 1], atol=1e-9)
        np.testing.assert_allclose(y[1:, ax], Py0 @ x0 + Pyu @ u, atol=1e-9)


# ---------------------------------------------------------------------------
# Constant omega vs the analytic solution of eq. 4.2
# ---------------------------------------------------------------------------
def _analytic_constant_omega(plan, w0, t):
    """Closed-form reverse solution of xi_dot = w0 (xi - r) for the
    piecewise cubic VRP r = eCMP + [0, 0, g / w0^2]: on each piece
    xi = xi_p + C e^{w0 tau} with xi_p = r + r'/w0 + r''/w0^2 + r'''/w0^3."""
    ecmp = mut.ecmp_plan(plan)
    b, s0, s1 = ecmp.breaks, ecmp.start.copy(), ecmp.end.copy()
    s0[:, 2] += G / w0 ** 2
    s1[:, 2] += G / w0 ** 2
    out = np.empty((len(t), 3))
    xi_end = s1[-1].copy()                 # at rest above the final centre
    for p in range(len(b) - 2, -1, -1):
        T = b[p + 1] - b[p]
        d = s1[p] - s0[p]
        # r(tau) = s0 + d (3 tau^2 / T^2 - 2 tau^3 / T^3)
        c2, c3 = 3.0 * d / T ** 2, -2.0 * d / T ** 3

        def xi_p(tau):
            tau = np.asarray(tau)[:, None]
            r = s0[p] + c2 * tau ** 2 + c3 * tau ** 3
            r1 = 2 * c2 * tau + 3 * c3 * tau ** 2
            r2 = 2 * c2 + 6 * c3 * tau
            r3 = 6 * c3 + 0 * tau
            return r + r1 / w0 + r2 / w0 ** 2 + r3 / w0 ** 3

        C = (xi_end - xi_p([T])[0]) * math.exp(-w0 * T)
        sel = (t >= b[p] - 1e-12) & (t <= b[p + 1] + 1e-12)
        tau = t[sel] - b[p]
        out[sel] = xi_p(tau) + C * np.exp(w0 * tau)[:, None]
        xi_end = xi_p([0.0])[0] + C
    return out


def test_constant_omega_matches_eq_4_2_analytic():
    """Constant omega on flat ground: the RK2 plan agrees with the analytic
    solution of eq. 4.2; the error shrinks as dt^2 and is < 1 mm at 1 ms."""
    plan = FootstepPlan.load(PLANS / "flat_4_steps.yaml")
    w0 = math.sqrt(G / plan.com_height_m)
    errs = {}
    for dt in (0.01, 0.005, 0.001):
        cfg = mut.DcmPlannerConfig(dt_s=dt, constant_omega=True)
        traj = mut.plan_dcm(plan, cfg)
        assert np.all(traj.omega == w0) and np.all(traj.omega_dot == 0.0)
        np.testing.assert_allclose(traj.vrp_nominal[:, 2] - traj.ecmp_nominal[:, 2],
                                   plan.com_height_m, rtol=1e-12)
        exact = _analytic_constant_omega(plan, w0, traj.t)
        errs[dt] = np.linalg.norm(traj.dcm_reverse - exact, axis=1).max()
    assert errs[0.001] < 1e-3
    assert 3.5 < errs[0.01] / errs[0.005] < 4.5
    assert 20.0 < errs[0.005] / errs[0.001] < 30.0
    # Negative check: a wrong omega in the oracle is far off.
    wrong = _analytic_constant_omega(plan, 1.1 * w0, traj.t)
    assert np.linalg.norm(traj.dcm_reverse - wrong, axis=1).max() > 5e-3


# ---------------------------------------------------------------------------
# Feasibility checks
# ---------------------------------------------------------------------------
def test_rho_and_beta_checks_name_the_time(stairs):
    """omega <= rho and omega^2 - omega_dot <= beta raise, naming t."""
    with pytest.raises(mut.InfeasiblePlanError, match=r"rho .* at t = "):
        mut.plan_dcm(stairs, mut.DcmPlannerConfig(rho=3.4))
    with pytest.raises(mut.InfeasiblePlanError, match=r"beta .* at t = "):
        mut.plan_dcm(stairs, mut.DcmPlannerConfig(beta=12.0))
    # A CoM plan below the eCMP fails at the first offending sample.
    low = FootstepPlan.from_dict({
        "initial": {"left_foot": [0, 0.1, 0, 0],
                    "right_foot": [0, -0.1, 0, 0]},
        "com_height_m": 0.8, "single_support_com_height_m": 0.05,
        "steps": [{"foot": "left", "pose": [0.2, 0.1, 0.28, 0],
                   "duration_s": 1.0, "double_support_s": 0.3}]})
    with pytest.raises(mut.InfeasiblePlanError,
                       match=r"not above the eCMP at t = 1\.\d+ s"):
        mut.plan_dcm(low)


# ---------------------------------------------------------------------------
# Tracking law (eqs. 3.19, 3.20)
# ---------------------------------------------------------------------------
def test_tracking_law_oracles():
    """On the reference with zero integral the commanded VRP is the planned
    VRP; at rest above the VRP the linear momentum rate is zero; the
    angular part is -b_k k."""
    w, wd = 3.4, 0.7
    a = w - wd / w
    xi_r = np.array([0.1, 0.2, 0.8])
    r_r = np.array([0.15, 0.1, 0.78])
    xi_dot_r = a * (xi_r - r_r)                       # (eq. 4.10)
    r = mut.vrp_command(xi_r, xi_r, xi_dot_r, np.zeros(3), w, wd,
                        (2.5, 2.5, 7.5), (0.75, 0.75, 0.75))
    np.testing.assert_allclose(r, r_r, atol=1e-15)
    # Error feedback: a DCM ahead of the reference pulls the VRP ahead.
    r2 = mut.vrp_command(xi_r + [0.01, 0, 0], xi_r, xi_dot_r, np.zeros(3),
                         w, wd, (2.5, 2.5, 7.5), (0, 0, 0))
    assert r2[0] - r_r[0] == pytest.approx(0.01 * (1 + 2.5 / a))
    h = mut.momentum_rate_desired(r_r, r_r, w, wd, 60.0,
                                  angular_momentum=[1.0, -2.0, 0.5], b_k=3.0)
    np.testing.assert_allclose(h, [-3.0, 6.0, -1.5, 0, 0, 0])
    with pytest.raises(ValueError, match="must be > 0"):
        mut.vrp_command(xi_r, xi_r, xi_dot_r, np.zeros(3), 1.0, 2.0, 1, 1)
    cfg = mut.DcmTrackerConfig()
    assert cfg.k_xi == (2.5, 2.5, 7.5) and cfg.k_Xi == (0.75,) * 3
    sim = mut.DcmTrackerConfig.simulation_ch4()
    assert sim.k_xi == (2.0,) * 3 and sim.k_Xi == (0.3,) * 3


def simulate_point_mass(reference, cfg, x0, xd0, bias, T, mass=60.0):
    """Closes the tracker (eq. 3.19 + eq. 3.20, ZOH at cfg.period_s)
    around m x_ddot = m (omega^2 - omega_dot)(x - r_vrp) + d, the plant
    integrated exactly over each tick.  Returns times and DCM errors."""
    Ts = cfg.period_s
    x, xd = np.array(x0, float), np.array(xd0, float)
    integ = np.zeros(3)
    ts, errs = [], []
    for n in range(int(round(T / Ts))):
        t = n * Ts
        ref = reference(t)
        w, wd = ref["omega"], ref["omega_dot"]
        xi = mut.dcm_from_com(x, xd, w)
        e = ref["dcm"] - xi
        ts.append(t)
        errs.append(e)
        r = mut.vrp_command(xi, ref["dcm"], ref["dcm_dot"], integ, w, wd,
                            cfg.k_xi, cfg.k_Xi)
        lam = w * w - wd
        # The VRP realised by the commanded momentum rate (eq. 3.20 then
        # eq. 3.7), held over the tick.
        l_dot = mut.momentum_rate_desired(x, r, w, wd, cfg.mass_kg)[3:]
        r = x - l_dot / (cfg.mass_kg * lam)
        sq = math.sqrt(lam)                 # expm([[0, 1], [lam, 0]] Ts)
        ch, sh = math.cosh(sq * Ts), math.sinh(sq * Ts)
        Ad = np.array([[ch, sh / sq], [sq * sh, ch]])
        for ax in range(3):
            # x'' = lam (x - r) + d/m  ->  shift by the equilibrium.
            xe = r[ax] - bias[ax] / (mass * lam)
            s = Ad @ np.array([x[ax] - xe, xd[ax]])
            x[ax], xd[ax] = s[0] + xe, s[1]
        integ = integ + Ts * e
    return np.array(ts), np.array(errs)


def _standing_reference(xi):
    w = math.sqrt(G / xi[2])
    ref = {"dcm": np.array(xi), "dcm_dot": np.zeros(3), "omega": w,
           "omega_dot": 0.0}
    return lambda t: ref


def test_tracker_removes_constant_force_bias():
    """With integral action a constant horizontal force bias leaves no DCM
    error; without it (k_Xi = 0) the error settles at d / (m omega k_xi)."""
    xi = np.array([0.05, 0.0, 0.8])
    bias = np.array([30.0, -20.0, 0.0])
    cfg = mut.DcmTrackerConfig()
    t, e = simulate_point_mass(_standing_reference(xi), cfg, xi, np.zeros(3),
                               bias, 30.0)
    assert np.abs(e[-1]).max() < 1e-3
    assert np.abs(e[t > 25.0]).max() < 2e-3
    p_only = mut.DcmTrackerConfig(k_Xi=(0.0, 0.0, 0.0))
    _, e2 = simulate_point_mass(_standing_reference(xi), p_only, xi,
                                np.zeros(3), bias, 30.0)
    w = math.sqrt(G / 0.8)
    expected = -bias[:2] / (60.0 * w * 2.5)
    np.testing.assert_allclose(e2[-1, :2], expected, rtol=0.05)
    assert np.abs(e2[-1, :2]).min() > 0.01


def test_tracker_drives_dcm_error_to_zero_on_walking_plan():
    """Tracking the 6 s walking plan (hardware gains): an initial 1.5 cm DCM
    error is removed (the closed loop is linear, so the difference between
    runs started off and on the reference is the error response), and the
    remaining error of a run started on the reference is the sampling error
    of the held VRP: it shrinks with the period (2 mm at 150 Hz, 0.2 mm at
    1.5 kHz), i.e. it vanishes in the continuous-time limit."""
    plan = FootstepPlan.load(PLANS / "bench_6s_flat.yaml")
    traj = mut.plan_dcm(plan)
    off = np.array([0.01, -0.01, 0.005])
    peak = {}
    for hz in (150.0, 1500.0):
        cfg = mut.DcmTrackerConfig(period_s=1.0 / hz)
        runs = [simulate_point_mass(traj.sample, cfg, traj.com[0] + d,
                                    traj.com_dot[0], np.zeros(3),
                                    traj.horizon_s) for d in (off, 0 * off)]
        t = runs[0][0]
        diff = np.linalg.norm(runs[0][1] - runs[1][1], axis=1)
        assert diff[0] == pytest.approx(np.linalg.norm(off))
        assert diff[t > 5.0].max() < 0.05 * diff[0]
        peak[hz] = np.linalg.norm(runs[1][1], axis=1).max()
    assert peak[1500.0] < 5e-4
    assert peak[150.0] / peak[1500.0] > 5.0


def test_horizontal_moment_shifts_ecmp_by_eq_4_14(stairs):
    """Desired moments [tau_x, tau_y] move the eCMP by
    [tau_y, -tau_x] / (m (g + zdd)) (eq. 4.14); the height plan and omega
    are unchanged."""
    base = mut.plan_dcm(stairs)
    tau = np.array([3.0, -6.0])
    traj = mut.plan_dcm(stairs, horizontal_moment=tau)
    zdd = base.com_height_nominal[:, 2]
    scale = 1.0 / (60.0 * (G + zdd))
    np.testing.assert_allclose(
        traj.ecmp_nominal[:, 0] - base.ecmp_nominal[:, 0], tau[1] * scale,
        rtol=1e-12)
    np.testing.assert_allclose(
        traj.ecmp_nominal[:, 1] - base.ecmp_nominal[:, 1], -tau[0] * scale,
        rtol=1e-12)
    np.testing.assert_array_equal(traj.ecmp_nominal[:, 2],
                                  base.ecmp_nominal[:, 2])
    np.testing.assert_array_equal(traj.omega, base.omega)


@pytest.mark.parametrize("offset", [(0, 0, 0), (0.04, -0.03, 0.0)])
def test_stored_ecmp_and_vrp_agree_through_eq_4_11(stairs, offset):
    """Everywhere, the MPC window included, the stored eCMP is the stored
    VRP lowered by g / (omega^2 - omega_dot) (eq. 4.11), also when the MPC
    starts 5 cm off the plan; after the window it is the nominal eCMP."""
    base = mut.plan_dcm(stairs)
    traj = mut.plan_dcm(stairs, initial_dcm=base.dcm[0] + np.array(offset))
    lam = traj.omega ** 2 - traj.omega_dot
    np.testing.assert_allclose(traj.ecmp[:, 0:2], traj.vrp[:, 0:2],
                               atol=1e-12)
    np.testing.assert_allclose(traj.vrp[:, 2] - traj.ecmp[:, 2], G / lam,
                               rtol=1e-12)
    N = traj.mpc_steps
    np.testing.assert_allclose(traj.ecmp[N + 1:], traj.ecmp_nominal[N + 1:],
                               atol=1e-12)
    if any(offset):
        assert np.abs(traj.ecmp[:N] - traj.ecmp_nominal[:N]).max() > 1e-3


# ---------------------------------------------------------------------------
# The planner against a reference computed step by step
# ---------------------------------------------------------------------------
# _reference_plan is the planner as it was before its arithmetic was
# restructured for speed: the blends evaluated by fancy indexing, omega by
# the sequential RK2 loop, the DCM and CoM by their affine maps in (K, 3)
# layout, the MPC's normal equations built in full and solved by
# scipy.linalg.cho_factor.  The fast planner must agree with it to 1e-9.
def _ref_eval(blend, t):
    b = blend.breaks
    i = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(b) - 2)
    T = b[i + 1] - b[i]
    s = np.clip((t - b[i]) / T, 0.0, 1.0)
    inside = ((t >= b[0]) & (t <= b[-1])).astype(float)
    if blend.degree == 3:
        h = s * s * (3.0 - 2.0 * s)
        hd = 6.0 * s * (1.0 - s) / T * inside
        hdd = (6.0 - 12.0 * s) / (T * T) * inside
    else:
        s2 = s * s
        h = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        hd = 30.0 * s2 * (1.0 - s) ** 2 / T * inside
        hdd = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (T * T) * inside
    d = blend.end[i] - blend.start[i]
    return (blend.start[i] + h[:, None] * d, hd[:, None] * d,
            hdd[:, None] * d)


def _ref_blends(plan, toe):
    p = stance_center(plan.initial_left_foot, plan.initial_right_foot)
    z = 0.5 * (plan.initial_left_foot[2] + plan.initial_right_foot[2]) \
        + plan.com_height_m
    br, e0, e1, z0, z1 = [], [], [], [], []
    for ph in plan.phases():
        if ph.kind == "double":
            target = (stance_center(ph.left, ph.right)
                      if ph.next_support == "both"
                      else sole_center(ph.foot_pose(ph.next_support)))
            zt = z
        else:
            target = foot_point(ph.foot_pose(ph.support), toe)
            zt = ph.foot_pose(ph.support)[2] + plan.single_support_com_height_m
        br.append(ph.t_start)
        e0.append(p)
        e1.append(target)
        z0.append([z])
        z1.append([zt])
        p, z = target, zt
    br.append(plan.duration_s)
    br = np.array(br)
    return (mut.PiecewiseBlend(br, np.array(e0), np.array(e1), 3),
            mut.PiecewiseBlend(br, np.array(z0), np.array(z1), 5))


def _ref_omega(a2, h, wf):
    w = np.empty(len(a2))
    w[-1] = wk = float(wf)
    for k in range(len(a2) - 2, -1, -1):
        f1 = wk * wk - a2[k + 1]                           # (eq. 4.16)
        wt = wk - h * f1
        wk = wk - 0.5 * h * (f1 + wt * wt - a2[k])
        w[k] = wk
    return w


def _ref_scan(P, q, x0):
    out = np.empty((len(P) + 1, q.shape[1]))
    out[0] = x0
    worst = float(np.max(np.abs(np.log(P))))
    chunk = len(P) if worst == 0.0 else max(16, int(230.0 / worst))
    x = out[0]
    for s in range(0, len(P), chunk):
        e = min(len(P), s + chunk)
        Gc = np.cumprod(P[s:e])
        out[s + 1:e + 1] = Gc[:, None] * (
            x + np.cumsum(q[s:e] / Gc[:, None], axis=0))
        x = out[e]
    return out


def _ref_mpc(xi0, xi_dot0, omega, omega_dot, vrp_ref, xi_ref, xi_dot_ref,
             dt, q, r, f):
    N = len(omega) - 1
    c = omega / (omega * omega - omega_dot)
    dt2 = dt * dt
    j = np.arange(N, dtype=float)
    g = 0.5 * dt2 - c[1:] * dt + dt2 * j
    s0 = N - j
    s1 = np.cumsum(g[::-1])[::-1]
    s2 = np.cumsum((g * g)[::-1])[::-1]
    mx = np.maximum.outer(np.arange(N), np.arange(N))
    PtP = (s2[mx] - dt2 * (j[:, None] + j[None, :]) * s1[mx]
           + dt2 * dt2 * (j[:, None] * j[None, :]) * s0[mx])
    y_free = (xi0[None, :] + (dt * np.arange(1, N + 1) - c[1:])[:, None]
              * xi_dot0[None, :] - vrp_ref[1:])
    t0 = np.cumsum(y_free[::-1], axis=0)[::-1]
    t1 = np.cumsum((g[:, None] * y_free)[::-1], axis=0)[::-1]
    Pty = t1 - dt2 * j[:, None] * t0
    p_row = 0.5 * dt2 + (N - 1 - j) * dt2
    v_row = np.full(N, dt)
    e_pos = xi0 + N * dt * xi_dot0 - xi_ref[N]
    e_vel = xi_dot0 - xi_dot_ref[N]
    A_u = q * PtP + f * (p_row[:, None] * p_row[None, :]
                         + v_row[:, None] * v_row[None, :])
    A_u[np.diag_indices(N)] += r
    b_u = -q * Pty - f * (p_row[:, None] * e_pos[None, :]
                          + v_row[:, None] * e_vel[None, :])
    u = scipy.linalg.cho_solve(scipy.linalg.cho_factor(A_u), b_u)
    xi_dot = np.vstack([xi_dot0, xi_dot0 + np.cumsum(dt * u, axis=0)])
    xi = np.vstack([xi0, xi0 + np.cumsum(dt * xi_dot[:-1] + 0.5 * dt2 * u,
                                         axis=0)])
    return xi, xi_dot, xi - c[:, None] * xi_dot


def _reference_plan(plan, cfg, start_time=0.0, initial_dcm=None,
                    horizontal_moment=None):
    g, t_f, t0 = cfg.gravity, plan.duration_s, start_time
    K = max(1, int(round((t_f - t0) / (cfg.dt_s or plan.dt_s))))
    t = t0 + (t_f - t0) * np.arange(K + 1) / K
    h = (t_f - t0) / K
    eb, hb = _ref_blends(plan, cfg.toe_off_offset_m)
    ecmp = _ref_eval(eb, t)[0].copy()
    z, zd, zdd = (a[:, 0] for a in _ref_eval(hb, t))
    if horizontal_moment is not None:
        tau = np.broadcast_to(np.asarray(horizontal_moment, float), (K + 1, 2))
        scale = 1.0 / (cfg.mass_kg * (g + zdd))
        ecmp[:, 0] += scale * tau[:, 1]
        ecmp[:, 1] -= scale * tau[:, 0]
    alpha2 = (zdd + g) / (z - ecmp[:, 2])
    if cfg.constant_omega:
        omega = np.full(K + 1, math.sqrt(g / plan.com_height_m))
        omega_dot = np.zeros(K + 1)
    else:
        omega = _ref_omega(alpha2, h, math.sqrt(alpha2[-1]))
        omega_dot = omega * omega - alpha2
    lam = omega * omega - omega_dot
    vrp = ecmp.copy()
    vrp[:, 2] += g / lam
    a = omega - omega_dot / omega
    a0, a1 = a[:-1], a[1:]
    P = 1.0 - 0.5 * h * (a0 + a1) + 0.5 * h * h * a0 * a1
    qq = 0.5 * h * ((a1 * (1.0 - h * a0))[:, None] * vrp[1:]
                    + a0[:, None] * vrp[:-1])
    xi_rev = _ref_scan(P[::-1], qq[::-1], vrp[-1])[::-1]
    xi_dot_rev = a[:, None] * (xi_rev - vrp)
    if initial_dcm is not None:
        xi0 = np.asarray(initial_dcm, float)
    elif t0 == 0.0:
        xi0 = (plan.initial_com_position()
               + plan.initial_com_velocity / omega[0])
    else:
        xi0 = xi_rev[0].copy()
    N = min(K, int(round(cfg.mpc_window_s / h)))
    dcm, dcm_dot, vrp_out = xi_rev.copy(), xi_dot_rev.copy(), vrp.copy()
    if N > 0:
        out = _ref_mpc(xi0, a[0] * (xi0 - vrp[0]), omega[:N + 1],
                       omega_dot[:N + 1], vrp[:N + 1], xi_rev[:N + 1],
                       xi_dot_rev[:N + 1], h, cfg.mpc_q, cfg.mpc_r,
                       cfg.mpc_f)
        dcm[:N + 1], dcm_dot[:N + 1], vrp_out[:N + 1] = out
    x0 = plan.initial_com_position() if t0 == 0.0 else dcm[0]
    w0, w1 = omega[:-1], omega[1:]
    P = 1.0 - 0.5 * h * w0 - 0.5 * h * w1 * (1.0 - h * w0)
    qq = 0.5 * h * ((w0 * (1.0 - h * w1))[:, None] * dcm[:-1]
                    + w1[:, None] * dcm[1:])
    com = _ref_scan(P, qq, x0)
    ecmp_out = vrp_out.copy()
    ecmp_out[:, 2] -= g / lam
    return {"t": t, "ecmp_nominal": ecmp, "alpha": np.sqrt(alpha2),
            "com_height_nominal": np.stack([z, zd, zdd], axis=1),
            "omega": omega, "omega_dot": omega_dot, "vrp_nominal": vrp,
            "dcm_reverse": xi_rev, "dcm_dot_reverse": xi_dot_rev,
            "dcm": dcm, "dcm_dot": dcm_dot, "vrp": vrp_out,
            "ecmp": ecmp_out, "com": com,
            "com_dot": omega[:, None] * (dcm - com)}


@pytest.mark.parametrize("name, kwargs, changes", [
    ("bench_6s_flat", {}, {}),
    ("fig4_5_stairs", {}, {}),
    ("fig4_5_stairs", {}, {"dt_s": 0.0025}),
    ("fig4_5_stairs", {"start_time": 0.7, "initial_dcm": [0.05, 0.01, 0.9]},
     {}),
    ("flat_4_steps", {"start_time": 0.7, "initial_dcm": [0.05, 0.01, 0.9]},
     {}),
    ("cinder_blocks", {"horizontal_moment": [3.0, -6.0]}, {}),
    ("cinder_blocks", {}, {"constant_omega": True}),
    ("walk_cement", {}, {"mpc_window_s": 0.0}),
])
def test_plan_matches_step_by_step_reference(name, kwargs, changes):
    """Every array of the plan equals the reference to 1e-9 (m, m/s, rad/s;
    observed <= 3e-10, in the MPC window's DCM velocity: the MPC's normal
    equations weigh the final state by f = 1e6, so it turns the 1e-14
    rounding-level difference of the two omega solvers into 1e-10)."""
    plan = FootstepPlan.load(PLANS / f"{name}.yaml")
    cfg = mut.DcmPlannerConfig(**changes)
    traj = mut.plan_dcm(plan, cfg, **kwargs)
    ref = _reference_plan(plan, cfg, **kwargs)
    for key, want in ref.items():
        got = getattr(traj, key)
        assert got.shape == want.shape, key
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9,
                                   err_msg=key)
    # Outside the MPC window and the omega solve the arithmetic is the same
    # operation for operation: the blends agree exactly.
    for key in ("t", "ecmp_nominal", "alpha", "com_height_nominal"):
        np.testing.assert_array_equal(getattr(traj, key), ref[key], key)


def test_omega_newton_equals_sequential_rk2(stairs):
    """The Newton solve of the RK2 steps (eq. 4.16) gives the sequential
    recursion's omega to rounding: from alpha, from a poor start, and on a
    40 s horizon (the product scan in chunks).  From a start so far off
    that a slope is not positive it falls back to the sequential loop."""
    traj = mut.plan_dcm(stairs)
    a2 = traj.alpha ** 2
    long = np.concatenate([a2] * 8)
    for alpha2, h in ((a2, traj.dt), (a2, 0.5 * traj.dt), (long, traj.dt)):
        want = _ref_omega(alpha2, h, math.sqrt(alpha2[-1]))
        got = mut.reverse_rk2_omega(alpha2, h, math.sqrt(alpha2[-1]))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
        far = mut.reverse_rk2_omega(alpha2, h, math.sqrt(alpha2[-1]),
                                    guess=np.full_like(alpha2, 1.0))
        np.testing.assert_allclose(far, want, rtol=0, atol=1e-13)
    # omega = 300 rad/s, h = 5 ms: f1 = 9e4, w~ = -150, slope = -2.
    np.testing.assert_array_equal(
        mut.reverse_rk2_omega(a2, traj.dt, traj.alpha[-1],
                              guess=np.full_like(a2, 300.0)),
        _ref_omega(a2, traj.dt, traj.alpha[-1]))


def test_blend_eval_agrees_with_grid_path(stairs):
    """PiecewiseBlend.eval (any times, outside the breaks too) equals the
    step-by-step reference evaluation exactly."""
    ecmp, height = mut.ecmp_plan(stairs), mut.com_height_plan(stairs)
    t = np.concatenate([[-0.5], np.linspace(0.0, stairs.duration_s, 777),
                        [stairs.duration_s + 1.0]])
    for blend in (ecmp, height):
        for got, want in zip(blend.eval(t), _ref_eval(blend, t)):
            np.testing.assert_array_equal(got, want)
