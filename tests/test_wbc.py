"""Whole-body QP controller (Sec. 3.4): dynamics terms, eq. 3.18, statics,
fallbacks."""

import math

import numpy as np
import pytest

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.control import wbc as mut
from thor_drake.control.stand import (StandBehavior, StandConfig,
                                      initial_foot_poses)


@pytest.fixture(scope="module")
def cm():
    return mut.ControllerModel()


def random_state(cm, rng, v_scale=1.0):
    """A random configuration inside the joint limits with a random base
    pose, and random velocities."""
    p, ctx = cm.plant, cm.plant.CreateDefaultContext()
    q = np.zeros(cm.nq)
    quat = rng.normal(size=4)
    q[cm.base_q:cm.base_q + 4] = quat / np.linalg.norm(quat)
    q[cm.base_q + 4:cm.base_q + 7] = rng.normal(size=3)
    q[cm.qi] = rng.uniform(cm.lower, cm.upper)
    v = v_scale * rng.normal(size=cm.nv)
    p.SetPositionsAndVelocities(ctx, np.concatenate([q, v]))
    return np.concatenate([q, v])


def test_centroidal_momentum_matrix_matches_plant_momentum(cm):
    """A v equals the plant's spatial momentum about the CoM (1e-9)."""
    rng = np.random.default_rng(1)
    p = cm.plant
    ctx = p.CreateDefaultContext()
    for _ in range(10):
        x = random_state(cm, rng)
        t = cm.terms(x)
        p.SetPositionsAndVelocities(ctx, x)
        L = p.CalcSpatialMomentumInWorldAboutPoint(
            ctx, p.CalcCenterOfMassPositionInWorld(ctx))
        h = np.concatenate([L.rotational(), L.translational()])
        assert np.linalg.norm(t.A @ x[cm.nq:] - h) <= 1e-9 * max(
            1.0, np.linalg.norm(h))
        # Linear rows: m * J_com.
        from pydrake.multibody.tree import JacobianWrtVariable
        Jcom = p.CalcJacobianCenterOfMassTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, p.world_frame(), p.world_frame())
        np.testing.assert_allclose(t.A[3:], cm.mass * Jcom, atol=1e-9)


def _advance(cm, x, eps):
    """The state after eps seconds at constant v (qdd = 0): joints and base
    position move linearly, the base rotates at its (world) angular
    velocity."""
    from pydrake.math import RotationMatrix
    from pydrake.common.eigen_geometry import Quaternion

    from thor_drake.estimation.state_estimator import _exp_so3

    q, v = x[:cm.nq].copy(), x[cm.nq:]
    b = cm.base_q
    quat = q[b:b + 4]
    R = RotationMatrix(Quaternion(quat / np.linalg.norm(quat))).matrix()
    R = _exp_so3(v[0:3] * eps) @ R
    qq = RotationMatrix(R).ToQuaternion()
    q[b:b + 4] = [qq.w(), qq.x(), qq.y(), qq.z()]
    q[b + 4:b + 7] += eps * v[3:6]
    q[cm.qi] += eps * v[cm.vi]
    return np.concatenate([q, v])


def test_adot_v_matches_finite_differences(cm):
    """Adot v = d/dt (A v) at qdd = 0, central differences (error
    O(eps^2) ~ 1e-8 relative at eps = 1e-5)."""
    rng = np.random.default_rng(2)
    for _ in range(6):
        x = random_state(cm, rng)
        eps = 1e-5
        hp = cm.terms(_advance(cm, x, eps)).h
        hm = cm.terms(_advance(cm, x, -eps)).h
        fd = (hp - hm) / (2 * eps)
        adv = cm.terms(x).Adot_v
        assert np.linalg.norm(adv) > 1.0   # not trivially zero
        assert np.linalg.norm(adv - fd) <= 1e-6 * np.linalg.norm(adv)


def _stand_refs(cm, x, dcm=None):
    q_nom = model.nominal_joint_positions()
    feet, R = initial_foot_poses(cm, q_nom)
    beh = StandBehavior(config=StandConfig(), foot_poses=feet, pelvis_R=R,
                        q_reference=q_nom)
    refs = beh.references(0.0)
    if dcm is not None:
        refs.dcm = dcm
    return refs


def _id_check(cm, core, x, sol):
    """Plant inverse dynamics with the QP's qdd and contact forces."""
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.tree import MultibodyForces

    p = cm.plant
    ctx = p.CreateDefaultContext()
    p.SetPositionsAndVelocities(ctx, x)
    forces = MultibodyForces(p)
    p.CalcForceElementsContribution(ctx, forces)
    for k, foot in enumerate(cv.FEET):
        body = p.GetBodyByName(cv.SOLE_BODIES[foot])
        R_WB = body.EvalPoseInWorld(ctx).rotation().matrix()
        for j in range(4):
            # Point and force both expressed in the sole body frame.
            body.AddInForce(ctx, cm.corners[:, j], SpatialForce(
                np.zeros(3), R_WB.T @ sol.f[4 * k + j]), body.body_frame(),
                forces)
    return p.CalcInverseDynamics(ctx, sol.qdd, forces)


@pytest.mark.parametrize("seed", [3, 4])
def test_torques_equal_inverse_dynamics(cm, seed):
    """Eq. 3.18 torques == CalcInverseDynamics(qdd, contact forces) (1e-9
    relative) and the floating-base rows of the ID vanish (eq. 3.13 is
    exactly the top of eq. 3.1), at moving double-support states."""
    rng = np.random.default_rng(seed)
    core = mut.WbcCore(mut.WbcConfig(), cm)
    x = cm.default_state()
    x[cm.qi] += 0.02 * rng.normal(size=30)
    x[cm.nq:] = 0.2 * rng.normal(size=cm.nv)
    com = cm.terms(x).com
    r = core.tick(x, _stand_refs(cm, x, com + [0.01, 0.0, 0.0]),
                  np.zeros(18), np.zeros(30))
    assert r.status == mut.STATUS_OK
    sol = r.solution
    tau_id = _id_check(cm, core, x, sol)
    assert np.linalg.norm(tau_id[cm.vi] - sol.tau) <= 1e-9 * np.linalg.norm(
        sol.tau)
    # Base rows: residual of the eq. 3.13 equality at solver tolerance.
    assert np.linalg.norm(tau_id[0:6]) < 1e-3 * np.linalg.norm(sol.tau)
    # A wrong contact point (the sphere centres, 1 cm higher) breaks it.
    cm_bad = cm.corners.copy()
    cm.corners = cm_bad + np.array([[0], [0], [0.01]])
    try:
        tau_bad = _id_check(cm, core, x, sol)
    finally:
        cm.corners = cm_bad
    assert np.linalg.norm(tau_bad[cm.vi] - sol.tau) > 1e-6 * \
        np.linalg.norm(sol.tau)


def static_deficit_bound(cfg, mass):
    """Relative shortfall of sum f_z below m g at a static state.

    With v = 0 and the DCM at its reference, hdot_d = 0.  Scaling the
    optimal contact coefficients rho* by s changes the net normal force F
    and costs w_l (F - m g)^2 (linear momentum) + lambda_rho s^2 |rho*|^2;
    every other cost only grows when F leaves m g (a non-zero momentum rate
    needs qdd != 0).  Stationarity in s gives
    (m g - F) / (m g) <= c / (w_l + c),  c = lambda_rho |rho*|^2 / F^2.
    |rho|^2 / F^2 is largest when one pyramid edge carries everything
    (rho = F sqrt(1 + mu^2)), so a priori
    (m g - F) / (m g) <= lambda_rho (1 + mu^2) / w_l
    (1.4e-5 for the defaults), plus the solver's equality tolerance
    eps_abs / (m g) + eps_rel.
    """
    mu = cfg.friction_coefficient
    reg = cfg.weights.rho_regularization * (1 + mu * mu) / \
        cfg.weights.linear_momentum
    tol = cfg.solver_tolerance / (mass * mut.GRAVITY) + cfg.solver_tolerance
    return reg, tol


@pytest.mark.parametrize("solver", ["osqp", "clarabel"])
def test_static_contact_forces_sum_to_weight(cm, solver):
    """Sum f_z = m g within the derived bound (<< 1%)."""
    cfg = mut.WbcConfig(solver=solver)
    core = mut.WbcCore(cfg, cm)
    x = cm.default_state()
    com = cm.terms(x).com
    r = core.tick(x, _stand_refs(cm, x, com), np.zeros(18), np.zeros(30))
    assert r.status == mut.STATUS_OK
    mg = cm.mass * mut.GRAVITY
    reg, tol = static_deficit_bound(cfg, cm.mass)
    assert reg + tol < 0.01
    F = r.f[:, 2].sum()
    assert abs(F - mg) / mg <= reg + tol
    # Both feet carry load; forces inside the friction pyramid.
    assert r.f[:4, 2].sum() > 0.3 * mg and r.f[4:, 2].sum() > 0.3 * mg
    mu = cfg.friction_coefficient
    assert np.all(np.abs(r.f[:, 0]) + np.abs(r.f[:, 1])
                  <= mu * r.f[:, 2] + 1e-6)


def test_static_deficit_follows_regularisation(cm):
    """Negative check of the derivation: with a heavy force regularisation
    the shortfall is visible and equals c / (w_l + c) with c from the
    solution's own rho (first-order stationarity), within the a priori
    bound."""
    cfg = mut.WbcConfig(solver="clarabel", solver_tolerance=1e-9)
    cfg.weights.rho_regularization = 0.1
    core = mut.WbcCore(cfg, cm)
    x = cm.default_state()
    com = cm.terms(x).com
    r = core.tick(x, _stand_refs(cm, x, com), np.zeros(18), np.zeros(30))
    mg = cm.mass * mut.GRAVITY
    reg, _ = static_deficit_bound(cfg, cm.mass)
    F = r.f[:, 2].sum()
    deficit = (mg - F) / mg
    rho = r.solution.rho
    c = cfg.weights.rho_regularization * (rho @ rho) / F ** 2
    predicted = c / (cfg.weights.linear_momentum + c)
    assert deficit > 1e-4                      # visible
    assert deficit <= reg
    assert abs(deficit - predicted) <= 0.05 * predicted


def test_dense_solvers_match_osqp(cm):
    """quadprog (the Sec. 3.4.5 algorithm) on the program's own matrices
    and OSQP through MathematicalProgram reach the same optimum: objective
    within OSQP's tolerance, same qdd and net contact wrench.  (The split of
    the internal force between the feet has curvature lambda_rho only, so
    OSQP resolves it to ~1 N m of leg torque; the dense exact solvers agree
    to 1e-6.)"""
    rng = np.random.default_rng(5)
    x = cm.default_state()
    x[cm.qi] += 0.01 * rng.normal(size=30)
    x[cm.nq:] = 0.1 * rng.normal(size=cm.nv)
    com = cm.terms(x).com
    out, obj = {}, {}
    solvers = ["osqp", "quadprog"]
    try:
        import proxsuite  # noqa: F401
        solvers.append("proxsuite")
    except ImportError:
        pass
    for solver in solvers:
        core = mut.WbcCore(mut.WbcConfig(solver=solver), cm)
        r = core.tick(x, _stand_refs(cm, x, com + [0.005, -0.003, 0]),
                      np.zeros(18), np.zeros(30))
        assert r.status == mut.STATUS_OK
        out[solver] = r.solution
        H, g = core.qp.dense_matrices()[:2]
        z = np.concatenate([r.solution.qdd, r.solution.rho])
        obj[solver] = 0.5 * z @ H @ z + g @ z
    a, b = out["osqp"], out["quadprog"]
    assert obj["osqp"] >= obj["quadprog"] - 1e-6 * abs(obj["quadprog"])
    assert obj["osqp"] - obj["quadprog"] <= 1e-4 * abs(obj["quadprog"])
    np.testing.assert_allclose(a.qdd, b.qdd, atol=1e-3)
    np.testing.assert_allclose(a.f.sum(axis=0), b.f.sum(axis=0), atol=0.1)
    if "proxsuite" in out:
        c = out["proxsuite"]
        assert np.linalg.norm(c.tau - b.tau) <= 1e-5 * np.linalg.norm(b.tau)


def test_program_is_built_once_and_updated_in_place(cm):
    core = mut.WbcCore(mut.WbcConfig(), cm)
    prog = core.qp.prog
    n_costs = len(prog.GetAllCosts())
    n_cons = len(prog.GetAllConstraints())
    x = cm.default_state()
    refs = _stand_refs(cm, x, cm.terms(x).com)
    for _ in range(3):
        core.tick(x, refs, np.zeros(18), np.zeros(30))
    assert core.qp.prog is prog
    assert len(prog.GetAllCosts()) == n_costs
    assert len(prog.GetAllConstraints()) == n_cons
    assert prog.num_vars() == 36 + 32


def test_fallback_when_torque_limits_below_gravity_load(cm):
    """Infeasible QP (limits at 2% of the effort limits, below the gravity
    load): finite torques decaying from the last good ones, reported."""
    cfg = mut.WbcConfig(torque_limit_scale=0.02)
    core = mut.WbcCore(cfg, cm)
    x = cm.default_state()
    refs = _stand_refs(cm, x, cm.terms(x).com)
    last = np.full(30, 10.0)
    r = core.tick(x, refs, np.zeros(18), last)
    # The QP is feasible (its answer is to fall); the momentum objective
    # misses by ~m g, so the solution is reported inadmissible.
    assert r.solution.success
    assert r.status == mut.STATUS_INADMISSIBLE
    assert np.all(np.isfinite(r.tau))
    decay = math.exp(-1.0 / cfg.rate_hz / cfg.fallback_decay_s)
    np.testing.assert_allclose(r.tau, last * decay)
    # The same state with normal limits solves (the limits were the cause).
    ok = mut.WbcCore(mut.WbcConfig(), cm).tick(x, refs, np.zeros(18),
                                                 last)
    assert ok.status == mut.STATUS_OK


def _run_leaf(cm, x, cfg, ticks=3):
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    sys = mut.WholeBodyController(config=cfg, controller_model=cm)
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("state_estimated").FixValue(ctx, x)
    refs = _stand_refs(cm, np.nan_to_num(x))
    sys.GetInputPort("task_references").FixValue(
        ctx, AbstractValue.Make(refs))
    sim = Simulator(sys, ctx)
    sim.AdvanceTo((ticks - 0.5) / cfg.rate_hz)
    out = {name: sys.GetOutputPort(name).Eval(ctx) for name in (
        "joint_torque_feedforward", "solve_status", "joint_velocity_desired",
        "joint_position_desired", "qdd_optimized")}
    return out


def test_leaf_system_nan_state_fallback(cm):
    """A NaN in the estimated state: finite outputs, status reported and
    every tick counted."""
    x = cm.default_state()
    x[cm.qi[3]] = np.nan
    out = _run_leaf(cm, x, mut.WbcConfig(), ticks=3)
    st = out["solve_status"]
    assert st[0] == mut.STATUS_BAD_STATE
    assert st[2] == 3 and st[3] == 3
    for v in out.values():
        assert np.all(np.isfinite(v))


def test_leaf_system_nominal_tick(cm):
    """At the nominal standing state the torques hold the robot: finite,
    status ok, within the effort limits, knees loaded."""
    x = cm.default_state()
    out = _run_leaf(cm, x, mut.WbcConfig(), ticks=2)
    st = out["solve_status"]
    assert st[0] == mut.STATUS_OK and st[2] == 0
    tau = out["joint_torque_feedforward"]
    assert np.all(np.abs(tau) <= cm.effort)
    knee = cv.index_of("l_knee_pitch")
    assert abs(tau[knee]) > 10.0


def test_config_validation():
    from thor_drake.errors import ThorInputError

    with pytest.raises(ThorInputError, match="solver"):
        mut.validate_config(mut.WbcConfig(solver="cplex"))
    with pytest.raises(ThorInputError, match="rate_hz"):
        mut.validate_config(mut.WbcConfig(rate_hz=0.0))
    with pytest.raises(ThorInputError, match="dcm_kp"):
        mut.validate_config(mut.WbcConfig(dcm_kp=[1.0, 2.0]))
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(ThorInputError, match="vertical_vrp_limit_m"):
            mut.validate_config(mut.WbcConfig(vertical_vrp_limit_m=bad))


def test_vertical_vrp_limit_saturates_only_the_vertical_correction(cm):
    """A 0.2 m vertical DCM error asks eq. 3.19 for a VRP some 0.8 m off
    the reference's height; vertical_vrp_limit_m holds it at the limit,
    leaves x and y as they were, and inf is eq. 3.19 itself."""
    x = cm.default_state()
    com = cm.terms(x).com
    refs = _stand_refs(cm, x, com + [0.01, -0.01, 0.2])
    om, omd = float(refs.omega), float(refs.omega_dot)
    z_ref = refs.dcm[2] - refs.dcm_dot[2] / (om - omd / om)

    def vrp(limit):
        core = mut.WbcCore(mut.WbcConfig(vertical_vrp_limit_m=limit), cm)
        return core.tick(x, refs, np.zeros(18), np.zeros(30)).log[6:9]

    free, held = vrp(math.inf), vrp(0.05)
    assert abs(free[2] - z_ref) > 0.5
    assert held[2] == pytest.approx(z_ref - 0.05 * np.sign(z_ref - free[2]),
                                    abs=1e-12)
    np.testing.assert_array_equal(held[:2], free[:2])
    wide = vrp(10.0)
    np.testing.assert_array_equal(wide, free)


def test_table_3_1_defaults():
    """Defaults are Table 3.1 / Sec. 3.7."""
    w, g = mut.WbcWeights(), mut.WbcGains()
    assert (w.linear_momentum, w.angular_momentum, w.arms, w.waist,
            w.contact_points, w.swing_foot_linear, w.swing_foot_angular,
            w.pelvis_angular) == (10, 1, 6, 100, 10000, 1000, 1000, 30)
    assert (g.arms_kp, g.arms_kd, g.waist_kp, g.waist_kd) == (15, 10, 40, 20)
    assert g.swing_foot_kp_linear == [150, 150, 200]
    assert g.pelvis_kp_angular == [70, 70, 30]
    assert g.pelvis_ki_angular == [50, 50, 30]
    cfg = mut.WbcConfig()
    assert cfg.dcm_kp == [2.5, 2.5, 7.5] and cfg.dcm_ki == [0.75] * 3
    assert cfg.joint_range_horizon_s == 0.15
    beta = mut.friction_basis(0.6)
    np.testing.assert_allclose(np.linalg.norm(beta, axis=0), 1.0)
    # Every edge lies on the cone |f_t| = mu f_n.
    np.testing.assert_allclose(np.abs(beta[0]) + np.abs(beta[1]),
                               0.6 * beta[2])


def test_bench_wbc_runs_and_matches_quadprog():
    """The benchmark solves the same QPs with quadprog; no timing is
    asserted, only that both agree and the figures are present."""
    from thor_drake.control.commands import run_bench_wbc

    r = run_bench_wbc(solver="osqp", ticks=12)
    assert r["failures"] == 0
    assert r["objective_rel_diff_max"] < 1e-3
    for k in ("tick_ms_median", "tick_ms_p99", "quadprog_solve_ms_median",
              "solve_ratio_to_quadprog"):
        assert r[k] > 0


def test_bench_wbc_defaults_to_the_controllers_solver(capsys):
    import json

    from thor_drake.cli import main
    from thor_drake.control.wbc import WbcConfig

    assert main(["bench", "wbc", "--ticks", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["results"]) == [WbcConfig().solver]


def test_cli_bad_input_exit_2(capsys):
    from thor_drake.cli import main

    assert main(["bench", "wbc", "--ticks", "3"]) == 2
    assert main(["push-sweep", "diagrams/stand_single.yaml",
                 "--max-impulse", "-1"]) == 2
    assert main(["push-sweep", "diagrams/stand.yaml"]) == 2
    err = capsys.readouterr().err
    assert "WholeBodyQp" in err


def test_actuator_force_rows_are_mechanism_forces(cm):
    """The parallel-pair rows equal f = J_l^-T tau of the SEA mechanism
    (actuation.mechanisms), and a low f_max binds them."""
    from thor_drake.actuation.mechanisms import make_leg_actuation

    act = make_leg_actuation()
    x = cm.default_state()
    refs = _stand_refs(cm, x, cm.terms(x).com + [0.01, 0.0, 0.0])
    core = mut.WbcCore(mut.WbcConfig(solver="quadprog"), cm)
    r = core.tick(x, refs, np.zeros(18), np.zeros(30))
    assert r.status == mut.STATUS_OK
    z = np.concatenate([r.solution.qdd, r.solution.rho])
    H, g, Aeq, beq, C, l, u, lb, ub = core.qp.dense_matrices()
    q12 = x[cm.qi][:12]
    f = act.forces_from_torques(q12, r.solution.tau[:12])
    rows = C[30:] @ z
    # Row value = f - f0 with the bounds shifted by the same f0.
    f0 = 0.5 * ((-2225.0 - l[30:]) + (2225.0 - u[30:]))
    idx = [i for (a, b) in core.qp.pairs for i in (a, b)]
    np.testing.assert_allclose(rows + f0, f[idx], rtol=1e-9, atol=1e-6)
    peak = np.max(np.abs(f[idx]))
    # Limit the pair actuators below the unconstrained peak: it binds.
    cfg = mut.WbcConfig(solver="quadprog",
                          actuator_force_limit_n=0.7 * peak)
    r2 = mut.WbcCore(cfg, cm).tick(x, refs, np.zeros(18), np.zeros(30))
    assert r2.status == mut.STATUS_OK
    f2 = act.forces_from_torques(q12, r2.solution.tau[:12])[idx]
    assert np.max(np.abs(f2)) <= 0.7 * peak * (1 + 1e-9)
    assert np.max(np.abs(f2)) >= 0.7 * peak * (1 - 1e-6)


@pytest.mark.parametrize("mode, t", [("double", 0.0), ("single", 3.0),
                                     ("single", 2.0)])
def test_quadprog_matches_osqp_at_static_state(cm, mode, t):
    """At the static nominal state, quadprog solves the QP of the stand
    references in double support, with the left foot lifted (t = 3 s of
    stand_single: its 16 rho entries pinned to 0 <= rho <= 0) and while
    it unloads (t = 2 s: rho capped at half).  Double support and lifted:
    the eq. 3.18 torques equal OSQP's to 1e-6 relative (OSQP's polish
    reaches the exact optimum).  Unloading, OSQP's polish does not succeed
    at its 1e-5 tolerance, and the weakly determined internal force split
    leaves its torques up to ~8 N m off: there the objectives agree to
    1e-5 relative and the net contact wrench to 0.1 N.  The pinned bounds
    reach quadprog as equalities, not as two opposite inequalities (which
    made Goldfarb-Idnani report "constraints are inconsistent")."""
    x = cm.default_state()
    q_nom = model.nominal_joint_positions()
    feet, R = initial_foot_poses(cm, q_nom)
    beh = StandBehavior(config=StandConfig(mode=mode), foot_poses=feet,
                        pelvis_R=R, q_reference=q_nom)
    refs = beh.references(t)
    out, obj = {}, {}
    for solver in ("osqp", "quadprog"):
        core = mut.WbcCore(mut.WbcConfig(solver=solver), cm)
        r = core.tick(x, refs, np.zeros(18), np.zeros(30))
        assert r.status == mut.STATUS_OK, solver
        out[solver] = r
        H, g = core.qp.dense_matrices()[:2]
        z = np.concatenate([r.solution.qdd, r.solution.rho])
        obj[solver] = 0.5 * z @ H @ z + g @ z
    a, b = out["osqp"], out["quadprog"]
    if t == 2.0:
        assert obj["osqp"] - obj["quadprog"] <= 1e-5 * abs(obj["quadprog"])
        np.testing.assert_allclose(a.f.sum(axis=0), b.f.sum(axis=0),
                                   atol=0.1)
    else:
        assert np.linalg.norm(a.tau - b.tau) <= 1e-6 * np.linalg.norm(
            b.tau)
    lb, ub = core.qp.dense_matrices()[7:9]
    pinned = int(np.sum(lb == ub))
    assert pinned == (16 if t == 3.0 else 0)
    # quadprog's equality count: 6 centroidal rows + the pinned bounds.
    assert core.qp.dense._meq == 6 + pinned


def test_quadprog_runs_stand_single_without_failures():
    """3 s of stand_single (DCM shift, unload, lift: before the push) with
    quadprog as the running solver: no QP failure, not fallen (~4 s)."""
    from pathlib import Path

    from thor_drake.run import run
    from thor_drake.scenario import load_scenario

    path = Path(__file__).resolve().parent.parent / "diagrams"
    s = load_scenario(path / "stand_single.yaml",
                      overrides=["controller.solver=quadprog",
                                 "metrics.settle_time_s=2.0"])
    m = run(scenario=s, duration=3.0).metrics
    assert m["qp_ticks"] >= 450
    assert m["qp_failures"] == 0
    assert not m["fell"]


def _sole_moments(cm, x, f):
    """(2, 2): each foot's x and y moment of its corner forces about the
    centre of its contact points (N m)."""
    p = cm.terms(x).p_corners
    out = np.zeros((2, 2))
    for k in range(2):
        pk = p[4 * k:4 * k + 4]
        out[k] = np.cross(pk - pk.mean(axis=0), f[4 * k:4 * k + 4]).sum(
            axis=0)[0:2]
    return out


@pytest.mark.parametrize("w_cop", [0.0, 0.03])
def test_cop_regularization_moves_the_cop_by_load_split(cm, w_cop):
    """Double support, DCM reference 5 cm to the right.  The minimum-norm
    rho spreads the needed moment over all eight corners, so each sole's
    own CoP shifts (a moment about its centre); the CoP regularization
    makes the load split between the feet do it: each sole's moment falls
    below a third of its unregularized value, while the net wrench on the
    robot stays the same (to 0.5 N and 0.5 N m)."""
    x = cm.default_state()
    com = cm.terms(x).com
    refs = _stand_refs(cm, x, com + np.array([0.0, -0.05, 0.0]))
    res = {}
    for w in (0.0, w_cop):
        cfg = mut.WbcConfig(rho_min_n=0.0)
        cfg.weights.cop_regularization = w
        core = mut.WbcCore(cfg, cm)
        r = core.tick(x, refs, np.zeros(18), np.zeros(30))
        assert r.status == mut.STATUS_OK
        res[w] = r
    m0 = np.abs(_sole_moments(cm, x, res[0.0].f))
    m1 = np.abs(_sole_moments(cm, x, res[w_cop].f))
    assert m0[:, 0].min() > 3.0          # both soles roll without it
    if w_cop > 0:
        assert np.all(m1[:, 0] < m0[:, 0] / 3.0)
        p = cm.terms(x).p_corners
        for r in (res[0.0], res[w_cop]):
            r.wrench = np.concatenate([np.cross(p - com, r.f).sum(axis=0),
                                       r.f.sum(axis=0)])
        np.testing.assert_allclose(res[w_cop].wrench[3:],
                                   res[0.0].wrench[3:], atol=0.5)
        np.testing.assert_allclose(res[w_cop].wrench[:3],
                                   res[0.0].wrench[:3], atol=0.5)


def test_rho_min_keeps_every_loaded_corner_loaded(cm):
    """With the CoP pushed towards the right foot (DCM reference 8 cm to
    the right), a corner carries less than the floor under eq. 3.16's
    rho >= 0; with ``rho_min_n`` every
    corner carries at least 4 rho_min / sqrt(1 + mu^2), and while a foot
    unloads (support fraction 1/2, stand_single at t = 2 s) its bound
    scales with the fraction."""
    x = cm.default_state()
    com = cm.terms(x).com
    refs = _stand_refs(cm, x, com + np.array([0.0, -0.08, 0.0]))
    fz = {}
    for rho_min in (0.0, 4.0):
        cfg = mut.WbcConfig(rho_min_n=rho_min)
        cfg.weights.cop_regularization = 0.0   # the bound alone
        core = mut.WbcCore(cfg, cm)
        r = core.tick(x, refs, np.zeros(18), np.zeros(30))
        assert r.status == mut.STATUS_OK
        fz[rho_min] = r.f[:, 2]
    mu = mut.WbcConfig().friction_coefficient
    floor = 4 * 4.0 / math.sqrt(1 + mu * mu)
    assert fz[0.0].min() < floor - 1.0
    assert fz[4.0].min() >= floor - 1e-6
    q_nom = model.nominal_joint_positions()
    feet, R = initial_foot_poses(cm, q_nom)
    beh = StandBehavior(config=StandConfig(mode="single"), foot_poses=feet,
                        pelvis_R=R, q_reference=q_nom)
    core = mut.WbcCore(mut.WbcConfig(rho_min_n=4.0), cm)
    refs = beh.references(2.0)
    frac = core.contact_upper(refs) / core.rho_max
    r = core.tick(x, refs, np.zeros(18), np.zeros(30))
    assert r.status == mut.STATUS_OK
    rho = r.solution.rho.reshape(8, 4)
    assert np.all(rho >= 4.0 * frac[:, None] - 1e-6)
    assert 0.0 < frac.min() < 1.0


def _pattern_cases(cm):
    """(config, state, references) covering the quadprog layouts: double
    support at moving bench states, a lifted foot (16 rho pinned), an
    unloading foot, a heel off its line, the minimum corner force with
    the CoP regularization, and torque limits of zero (every torque row
    pinned: equality columns from L)."""
    import dataclasses

    from thor_drake.control import tasks
    from thor_drake.control.commands import bench_states

    q_nom = model.nominal_joint_positions()
    feet, R = initial_foot_poses(cm, q_nom)
    stand = StandBehavior(config=StandConfig(), foot_poses=feet,
                          pelvis_R=R, q_reference=q_nom)
    single = StandBehavior(config=StandConfig(mode="single"),
                           foot_poses=feet, pelvis_R=R, q_reference=q_nom)
    states = bench_states(cm, 40, seed=3)
    cfg = mut.WbcConfig(solver="quadprog")
    out = [(cfg, states[k], stand.references(0.0)) for k in (0, 13, 27)]
    # The minimum corner force and the CoP regularization (a rho block
    # of G that changes every tick).
    ext = mut.WbcConfig(solver="quadprog", rho_min_n=4.0)
    ext.weights.cop_regularization = 0.03
    out += [(ext, states[13], stand.references(0.0)),
            (ext, states[9], single.references(2.0))]
    out += [(cfg, states[5], single.references(3.0)),
            (cfg, states[9], single.references(2.0)),
            (cfg, states[17], dataclasses.replace(
                stand.references(0.0),
                heel_contacts=(tasks.HEEL_OFF, tasks.HEEL_ON))),
            (mut.WbcConfig(solver="quadprog", torque_limit_scale=0.0),
             states[21], stand.references(0.0))]
    return out


def test_cached_quadprog_arrays_are_the_programs_qp(cm):
    """The arrays quadprog gets from the coefficient buffers (cached
    layout, factorized G) are the program's own QP: C, b and meq equal
    DenseQuadprog's layout of the matrices read back from the program
    exactly, a = -g, and R^-T H R^-1 = I for the program's H, on every
    layout (pinned rho, pinned torque rows); the solution equals
    DenseQuadprog's on the read-back matrices to 1e-9."""
    for cfg, x, refs in _pattern_cases(cm):
        core = mut.WbcCore(cfg, cm)
        r = core.tick(x, refs, np.zeros(18), np.zeros(30))
        Rinv, a, C, b, meq = core.qp.dense.arrays()
        m = core.qp.dense_matrices()
        ref = mut.DenseQuadprog()
        ok, z, _ = ref.solve(*m)
        assert ok and r.solution is not None
        np.testing.assert_array_equal(C, ref._Ct)
        np.testing.assert_array_equal(b, ref._b)
        assert meq == ref._meq
        np.testing.assert_array_equal(a, -m[1])
        H = m[0]
        np.testing.assert_array_equal(H, core.qp._Q)
        np.testing.assert_allclose(Rinv.T @ H @ Rinv, np.eye(len(a)),
                                   atol=1e-9)
        zz = np.concatenate([r.solution.qdd, r.solution.rho])
        assert np.max(np.abs(zz - z)) <= 1e-9 * max(1.0, np.abs(z).max())
    # The last case pinned every torque row: the layout has them among
    # the equalities (6 + 30 torque rows; no rho pinned).
    assert meq == 6 + cv.NUM_CONTROLLED


def test_program_read_after_a_quadprog_tick_is_that_ticks_qp(cm):
    """quadprog does not push every tick into the program; whoever reads
    it afterwards still gets the last tick's QP: after ticks at states A
    then B, the program's matrices equal those of a fresh controller that
    ticked B only, and differ from A's."""
    from thor_drake.control.commands import bench_states

    xa, xb = bench_states(cm, 60, seed=1)[0::59]
    refs = _stand_refs(cm, xa)

    def matrices(states):
        core = mut.WbcCore(mut.WbcConfig(solver="quadprog"), cm)
        for x in states:
            core.tick(x, refs, np.zeros(18), np.zeros(30))
        return core.qp.dense_matrices()

    ab, b, a = matrices([xa, xb]), matrices([xb]), matrices([xa])
    for u, v, w in zip(ab, b, a):
        np.testing.assert_array_equal(u, v)
    assert not np.array_equal(ab[4], a[4])


def test_other_solvers_solve_the_updated_program(cm):
    """With OSQP the coefficients reach the program on every update (the
    solve reads the program, not the buffers): after an update its
    bindings equal the buffers without being read through the program's
    accessors."""
    core = mut.WbcCore(mut.WbcConfig(solver="osqp"), cm)
    x = cm.default_state()
    x[cm.nq:] = 0.05
    core.tick(x, _stand_refs(cm, x), np.zeros(18), np.zeros(30))
    qp = core.qp
    np.testing.assert_array_equal(qp._cost.evaluator().Q(), qp._Q)
    np.testing.assert_array_equal(qp._lin.evaluator().GetDenseA(), qp._L)
    np.testing.assert_array_equal(qp._eq.evaluator().lower_bound(),
                                  qp._beq)
    np.testing.assert_array_equal(qp._box.evaluator().upper_bound(),
                                  qp._ub)


def test_dynamics_terms_match_the_plant(cm):
    """C = C(q, v) v - tau_g with tau_g from M[3:6]^T g equals the plant's
    bias term minus CalcGravityGeneralizedForces, and com_dot the plant's
    CoM velocity (1e-9), at random states."""
    rng = np.random.default_rng(11)
    p = cm.plant
    ctx = p.CreateDefaultContext()
    for _ in range(5):
        x = random_state(cm, rng)
        t = cm.terms(x)
        p.SetPositionsAndVelocities(ctx, x)
        C = p.CalcBiasTerm(ctx) - p.CalcGravityGeneralizedForces(ctx)
        assert np.linalg.norm(t.C - C) <= 1e-9 * np.linalg.norm(C)
        np.testing.assert_allclose(
            t.com_dot,
            p.CalcCenterOfMassTranslationalVelocityInWorld(ctx), atol=1e-9)


def test_sole_frame_terms_are_those_of_their_own_state(cm):
    """The sole-frame terms, computed on first use, belong to the state of
    their terms even when the model was moved to another state since:
    they equal the plant's sole-frame Jacobian, bias, pose and velocity at
    that state (and not at the other)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    rng = np.random.default_rng(12)
    xa, xb = random_state(cm, rng), random_state(cm, rng)
    ta = cm.terms(xa)
    cm.terms(xb)
    p = cm.plant
    ctx = p.CreateDefaultContext()
    p.SetPositionsAndVelocities(ctx, xa)
    kV, W = JacobianWrtVariable.kV, p.world_frame()
    for k, sf in enumerate(cm.sole_frame):
        J = p.CalcJacobianSpatialVelocity(ctx, kV, sf, np.zeros(3), W, W)
        np.testing.assert_allclose(ta.J_foot[k], J, atol=1e-12)
        a = p.CalcBiasSpatialAcceleration(ctx, kV, sf, np.zeros(3), W, W)
        np.testing.assert_allclose(ta.Jdot_v_foot[k], a.get_coeffs(),
                                   atol=1e-9)
        X = sf.CalcPoseInWorld(ctx)
        np.testing.assert_allclose(ta.X_foot[k][0], X.rotation().matrix(),
                                   atol=1e-12)
        np.testing.assert_allclose(ta.X_foot[k][1], X.translation(),
                                   atol=1e-12)
        np.testing.assert_allclose(ta.V_foot[k], J @ xa[cm.nq:],
                                   atol=1e-12)
    tb = cm.terms(xb)
    assert not np.allclose(tb.J_foot[0], ta.J_foot[0])


def test_contact_corners_are_copied_and_read_only():
    """Assigning ``corners`` takes a copy that cannot be changed in place
    (an in-place change would not reach the per-foot point arrays)."""
    cm = mut.ControllerModel()
    c = np.array(mut.SOLE_CORNERS, float)
    cm.corners = c
    c[0, 0] = 1.0
    assert cm.corners[0, 0] != 1.0
    with pytest.raises(ValueError):
        cm.corners[0, 0] = 1.0
