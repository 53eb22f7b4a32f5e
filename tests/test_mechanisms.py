"""Tests for thor_drake.actuation.mechanisms (Sec. 2.3.3 geometry).

Oracles: central finite differences of l(q), an independent pydrake
MultibodyPlant model of each mechanism, AutoDiffXd gradients, brute-force
vertex enumeration, and Table 2.1.
"""

import dataclasses
import itertools

import numpy as np
import pytest

from thor_drake import conventions
from thor_drake.actuation import mechanisms as mut
from thor_drake.errors import ThorInputError

RNG_SEED = 20140101
DEG = np.pi / 180.0

HIP = mut.ParallelMechanism(mut.LEFT_HIP_PARAMS)
ANKLE = mut.ParallelMechanism(mut.LEFT_ANKLE_PARAMS)
R_HIP = mut.ParallelMechanism(mut.LEFT_HIP_PARAMS.mirrored())
R_ANKLE = mut.ParallelMechanism(mut.LEFT_ANKLE_PARAMS.mirrored())
HIP_PITCH = mut.LeverMechanism(mut.LEFT_HIP_PITCH_PARAMS)
KNEE = mut.LeverMechanism(mut.LEFT_KNEE_PITCH_PARAMS)
R_KNEE = mut.LeverMechanism(mut.LEFT_KNEE_PITCH_PARAMS.mirrored())
PARALLEL = [HIP, ANKLE, R_HIP, R_ANKLE]
LEVERS = [HIP_PITCH, KNEE, R_KNEE]
ALL = PARALLEL + LEVERS

#: Table 2.1 torque capacity: per joint (min, max) of the per-point
#: maximum torque over the joint range [N*m] (the minimum side is its
#: negative).
TABLE_2_1 = {
    "l_hip_yaw": (74.0, 115.0),
    "l_hip_roll": (126.0, 175.0),
    "l_ankle_pitch": (173.0, 290.0),
    "l_ankle_roll": (62.0, 222.0),
}


def random_q(mech, rng, n=20):
    return rng.uniform(mech.q_lower, mech.q_upper, size=(n, mech.num_dofs))


def fd_jacobian(fn, q, h=1e-6):
    cols = []
    for j in range(len(q)):
        e = np.zeros(len(q))
        e[j] = h
        cols.append((fn(q + e) - fn(q - e)) / (2 * h))
    return np.array(cols).T


def capacity_ranges(mech, n=15):
    """{joint: (min over grid, max over grid)} of the per-point peak."""
    cap = mut.mechanism_capacity_over_range(mech, n=n)
    return {name: (cap[:, j].min(), cap[:, j].max())
            for j, name in enumerate(mech.joint_names)}


# -- Jacobian = dl/dq --------------------------------------------------------

@pytest.mark.parametrize("mech", ALL, ids=lambda m: m.name)
def test_jacobian_equals_finite_differences(mech):
    """J(q) equals central differences of l(q) at random q in range."""
    rng = np.random.default_rng(RNG_SEED)
    for q in random_q(mech, rng):
        J = mech.jacobian(q)
        assert J.shape == (mech.num_dofs, mech.num_dofs)
        np.testing.assert_allclose(J, fd_jacobian(mech.lengths, q),
                                   rtol=1e-6, atol=1e-9)


def test_literal_eq_2_4_first_axis_is_not_dl_dq():
    """Rotating BOTH axes by R(q) (eq. 2.4 literally) breaks J = dl/dq.

    Negative check: the FD test above would catch that implementation.
    """
    for mech in (HIP, ANKLE):
        q = np.array([0.3, 0.5])
        e1 = mut._unit(mech.params.first_axis)
        e2 = mut._unit(mech.params.second_axis)
        R1 = mut._rotation(mech.params.first_axis, np.cos(q[0]),
                           np.sin(q[0]))
        R2 = mut._rotation(mech.params.second_axis, np.cos(q[1]),
                           np.sin(q[1]))
        R = R1 @ R2
        r = R @ mech._r0
        n = (r - mech._p) / mech.lengths(q)
        m = np.cross(r.T, n.T)
        J_literal = m @ np.array([R @ e1, R @ e2]).T
        J_fd = fd_jacobian(mech.lengths, q)
        assert np.abs(J_literal[:, 0] - J_fd[:, 0]).max() > 1e-3
        # The second column is right either way (R e2 = R1 e2).
        np.testing.assert_allclose(J_literal[:, 1], J_fd[:, 1], atol=1e-9)
        np.testing.assert_allclose(mech.jacobian(q), J_fd, atol=1e-9)


def test_leg_actuation_matches_mechanisms_and_finite_differences():
    """The vectorised 12x12 J is block diagonal, equals the per-mechanism
    blocks and the central differences of LegActuation.lengths."""
    act = mut.make_leg_actuation()
    rng = np.random.default_rng(RNG_SEED)
    mask = np.zeros((12, 12), dtype=bool)
    for s in act.slices:
        mask[s, s] = True
    for _ in range(10):
        q = rng.uniform(act.q_lower, act.q_upper)
        J = act.jacobian(q)
        assert J.shape == (12, 12)
        assert np.all(J[~mask] == 0.0)
        np.testing.assert_allclose(J, fd_jacobian(act.lengths, q),
                                   rtol=1e-6, atol=1e-9)
        l2, J2 = act.lengths_and_jacobian(q)
        np.testing.assert_allclose(l2, act.lengths(q), rtol=0, atol=1e-15)
        np.testing.assert_allclose(J2, J, rtol=0, atol=1e-15)
        for (s, block), m in zip(act.jacobian_blocks(q), act.mechanisms):
            np.testing.assert_allclose(block, m.jacobian(q[s]),
                                       rtol=0, atol=1e-15)
            np.testing.assert_allclose(act.lengths(q)[s], m.lengths(q[s]),
                                       rtol=0, atol=1e-15)


def test_actuator_slots_follow_leg_joints():
    act = mut.make_leg_actuation()
    assert act.num_actuators == 12
    assert act.joint_names == conventions.LEG_JOINTS
    assert act.actuator_names[:6] == (
        "l_hip_act1", "l_hip_act2", "l_hip_pitch_act", "l_knee_pitch_act",
        "l_ankle_act1", "l_ankle_act2")
    assert act.actuator_names[6:] == tuple(
        "r_" + a[2:] for a in act.actuator_names[:6])
    assert len(set(act.actuator_names)) == 12
    assert mut.ACTUATOR_MAX_FORCE_N == 2225.0
    assert mut.ACTUATOR_CONTINUOUS_FORCE_N == 640.0
    assert mut.ACTUATOR_MAX_SPEED_M_S == 0.2


# -- Mirroring ---------------------------------------------------------------

@pytest.mark.parametrize("left,right", [(HIP, R_HIP), (ANKLE, R_ANKLE),
                                        (KNEE, R_KNEE)],
                         ids=["hip", "ankle", "knee"])
def test_right_leg_is_mirror_image(left, right):
    """l_right(q) = l_left(S q), J_right(q) = J_left(S q) S, with S = -1 on
    hip yaw, hip roll and ankle roll; right limits are mirrored."""
    S = np.array([mut._mirror_sign(n) for n in right.joint_names])
    rng = np.random.default_rng(RNG_SEED)
    np.testing.assert_allclose(
        np.minimum(S * right.q_lower, S * right.q_upper), left.q_lower)
    np.testing.assert_allclose(
        np.maximum(S * right.q_lower, S * right.q_upper), left.q_upper)
    for q in random_q(right, rng):
        np.testing.assert_allclose(right.lengths(q), left.lengths(S * q),
                                   atol=1e-15)
        np.testing.assert_allclose(right.jacobian(q),
                                   left.jacobian(S * q) * S, atol=1e-15)
        np.testing.assert_allclose(right.jacobian(q),
                                   fd_jacobian(right.lengths, q),
                                   rtol=1e-6, atol=1e-9)
    if left.num_dofs == 2:
        # Mirrored joints really flip: without S the lengths differ.
        q = np.array([0.3, 0.4])
        assert np.abs(right.lengths(q) - left.lengths(q)).max() > 1e-3
        cl, cr = capacity_ranges(left), capacity_ranges(right)
        for jl, jr in zip(left.joint_names, right.joint_names):
            np.testing.assert_allclose(cr[jr], cl[jl], rtol=1e-12)


# -- Statics and velocity round trips ----------------------------------------

@pytest.mark.parametrize("mech", ALL, ids=lambda m: m.name)
def test_statics_and_velocity_round_trips(mech):
    rng = np.random.default_rng(RNG_SEED)
    k = mech.num_dofs
    for q in random_q(mech, rng, 10):
        f = rng.uniform(-2225, 2225, k)
        tau = mech.torques_from_forces(q, f)
        np.testing.assert_allclose(tau, mech.jacobian(q).T @ f, atol=1e-12)
        np.testing.assert_allclose(mech.forces_from_torques(q, tau), f,
                                   rtol=1e-10, atol=1e-8)
        ldot = rng.uniform(-0.2, 0.2, k)
        qdot = mech.joint_velocities_from_actuator_velocities(q, ldot)
        np.testing.assert_allclose(mech.jacobian(q) @ qdot, ldot,
                                   atol=1e-14)


def test_leg_actuation_round_trips():
    act = mut.make_leg_actuation()
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(10):
        q = rng.uniform(act.q_lower, act.q_upper)
        J = act.jacobian(q)
        f = rng.uniform(-2225, 2225, 12)
        tau = act.torques_from_forces(q, f)
        np.testing.assert_allclose(tau, J.T @ f, atol=1e-12)
        np.testing.assert_allclose(act.forces_from_torques(q, tau), f,
                                   rtol=1e-10, atol=1e-8)
        ldot = rng.uniform(-0.2, 0.2, 12)
        qdot = act.joint_velocities_from_actuator_velocities(q, ldot)
        np.testing.assert_allclose(J @ qdot, ldot, atol=1e-14)
        np.testing.assert_allclose(qdot, np.linalg.solve(J, ldot),
                                   rtol=1e-10, atol=1e-12)


# -- Inverse position kinematics ---------------------------------------------

@pytest.mark.parametrize("mech", ALL, ids=lambda m: m.name)
def test_inverse_position_kinematics_recovers_q(mech):
    rng = np.random.default_rng(RNG_SEED)
    for q in random_q(mech, rng, 10):
        q_found = mech.joint_positions_from_lengths(mech.lengths(q))
        np.testing.assert_allclose(q_found, q, atol=1e-9)
    # Also from a guess near the answer.
    q_found = mech.joint_positions_from_lengths(mech.lengths(q), q + 0.05)
    np.testing.assert_allclose(q_found, q, atol=1e-9)


def test_leg_actuation_memo_returns_what_a_fresh_evaluation_gives():
    """The remembered evaluations (the SEA chain asks for the same joint
    vectors several times a tick) equal a fresh object's, bit for bit, for
    more vectors than the memo holds, and a caller writing into a returned
    array cannot change what the next call returns."""
    act = mut.make_leg_actuation()
    rng = np.random.default_rng(RNG_SEED)
    qs = [rng.uniform(act.q_lower, act.q_upper)
          for _ in range(act.MEMO_SIZE + 2)]
    f = rng.uniform(-500.0, 500.0, 12)
    for q in qs + qs[::-1] + qs:
        fresh = mut.make_leg_actuation()
        np.testing.assert_array_equal(act.lengths(q), fresh.lengths(q))
        np.testing.assert_array_equal(act.jacobian(q), fresh.jacobian(q))
        np.testing.assert_array_equal(act.forces_from_torques(q, f),
                                      fresh.forces_from_torques(q, f))
    l = act.lengths(qs[0])
    l[:] = 0.0
    _, J = act.lengths_and_jacobian(qs[0])
    J[:] = 0.0
    np.testing.assert_array_equal(act.lengths(qs[0]),
                                  mut.make_leg_actuation().lengths(qs[0]))
    np.testing.assert_array_equal(act.jacobian(qs[0]),
                                  mut.make_leg_actuation().jacobian(qs[0]))


def test_leg_inverse_position_kinematics_and_unreachable():
    act = mut.make_leg_actuation()
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(act.q_lower, act.q_upper)
    np.testing.assert_allclose(
        act.joint_positions_from_lengths(act.lengths(q)), q, atol=1e-9)
    l = act.lengths(q)
    l[4] = 1.0   # a 1 m ankle actuator cannot exist
    with pytest.raises(ThorInputError, match="l_ankle.*unreachable"):
        act.joint_positions_from_lengths(l)
    with pytest.raises(ThorInputError, match="unreachable"):
        HIP.joint_positions_from_lengths([0.05, 0.05])
    with pytest.raises(ThorInputError, match="unreachable"):
        KNEE.joint_positions_from_lengths([0.6])


# -- Table 2.1 torque capacity, singularity, plausibility --------------------

def table_2_1_errors(mechs):
    """Relative errors of the achieved capacity ranges vs Table 2.1."""
    errors = {}
    for m in mechs:
        for name, (lo, hi) in capacity_ranges(m).items():
            t_lo, t_hi = TABLE_2_1[name]
            errors[name] = (abs(lo - t_lo) / t_lo, abs(hi - t_hi) / t_hi)
    return errors


def test_table_2_1_torque_capacity_within_20_percent():
    """Per grid point tau = J^T f over f in {+-2225}^2 gives per-axis max
    and min; across the grid their extremes match Table 2.1 within 20%."""
    for m in (HIP, ANKLE):
        grid = mut.range_grid(m.q_lower, m.q_upper, 15)
        vertices = np.array(list(itertools.product([-2225.0, 2225.0],
                                                   repeat=2)))
        taus = np.array([[m.torques_from_forces(q, f) for f in vertices]
                         for q in grid])          # (grid, vertex, joint)
        per_max, per_min = taus.max(axis=1), taus.min(axis=1)
        for j, name in enumerate(m.joint_names):
            t_lo, t_hi = TABLE_2_1[name]
            for achieved, target in [
                    (per_max[:, j].min(), t_lo), (per_max[:, j].max(), t_hi),
                    (per_min[:, j].max(), -t_lo), (per_min[:, j].min(), -t_hi)]:
                assert abs(achieved - target) <= 0.2 * abs(target), (
                    name, achieved, target)
    errors = table_2_1_errors([HIP, ANKLE])
    assert max(max(e) for e in errors.values()) < 0.2


def test_table_2_1_check_rejects_wrong_geometry():
    """Negative check: halving the hip moment arms fails the 20% test."""
    p = mut.LEFT_HIP_PARAMS
    half = dataclasses.replace(p, moment_arms=tuple(
        tuple(0.5 * x for x in r) for r in p.moment_arms))
    errors = table_2_1_errors([mut.ParallelMechanism(half)])
    assert max(max(e) for e in errors.values()) > 0.2


def test_torque_capacity_equals_vertex_enumeration():
    act = mut.make_leg_actuation()
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(act.q_lower, act.q_upper)
    lo, hi = act.torque_capacity(q)
    taus = []
    # Each joint torque depends only on its own block's forces, so giving
    # every pair the same vertex and every lever the same sign covers all
    # per-joint extremes.
    for f1, f2, fl in itertools.product([-1.0, 1.0], repeat=3):
        f12 = 2225.0 * np.tile([f1, f2, fl, fl, f1, f2], 2)
        taus.append(act.torques_from_forces(q, f12))
    taus = np.array(taus)
    np.testing.assert_allclose(hi, taus.max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(lo, taus.min(axis=0), rtol=1e-12)
    lo2, hi2 = act.torque_capacity(q, f_max=640.0)
    np.testing.assert_allclose(hi2, hi * 640.0 / 2225.0, rtol=1e-12)
    with pytest.raises(ThorInputError, match="f_max"):
        act.torque_capacity(q, f_max=-1.0)


def test_joint_effort_limits():
    limits = mut.joint_effort_limits()
    assert tuple(limits) == conventions.LEG_JOINTS
    for side in ("l_", "r_"):
        for name, (lo, hi) in TABLE_2_1.items():
            assert limits[side + name[2:]] == pytest.approx(hi, rel=0.2)
    for s in conventions.LEG_JOINT_SUFFIXES:
        assert limits["l_" + s] == pytest.approx(limits["r_" + s],
                                                 rel=1e-12)
    # Levers: 2225 N x ~0.09 m peak moment arm.
    assert 0.08 * 2225 < limits["l_knee_pitch"] < 0.1 * 2225
    assert 0.08 * 2225 < limits["l_hip_pitch"] < 0.1 * 2225
    limits["l_hip_yaw"] = -1.0       # returns a copy
    assert mut.joint_effort_limits()["l_hip_yaw"] > 0


@pytest.mark.parametrize("mech", ALL, ids=lambda m: m.name)
def test_jacobian_non_singular_over_range(mech):
    """min |det J| over a fine grid is bounded away from 0, and the rows
    stay far from parallel (relative det)."""
    grid = mut.range_grid(mech.q_lower, mech.q_upper,
                          41 if mech.num_dofs == 2 else 201)
    dets, rel = [], []
    for q in grid:
        J = mech.jacobian(q)
        det = np.linalg.det(J)
        dets.append(abs(det))
        rel.append(abs(det) / np.prod(np.linalg.norm(J, axis=1)))
    if mech.num_dofs == 2:
        assert min(dets) > 5e-4        # [m^2], moment arms ~0.03-0.13 m
        assert min(rel) > 0.3
    else:
        assert min(dets) > 0.03        # [m], moment arm >= 3 cm


@pytest.mark.parametrize("mech", ALL, ids=lambda m: m.name)
def test_geometry_is_physically_plausible(mech):
    P = np.atleast_2d(mech._p.T if mech.num_dofs == 2 else mech._p)
    assert np.all((np.linalg.norm(P, axis=1) >= 0.09)
                  & (np.linalg.norm(P, axis=1) <= 0.35))
    grid = mut.range_grid(mech.q_lower, mech.q_upper, 21)
    L = np.array([mech.lengths(q) for q in grid])
    assert L.min() >= 0.2 and L.max() <= 0.45


# -- AutoDiffXd ---------------------------------------------------------------

@pytest.mark.parametrize("mech", [HIP, ANKLE, R_HIP, KNEE],
                         ids=lambda m: m.name)
def test_autodiff_gradients_match_jacobian(mech):
    from pydrake.autodiffutils import (ExtractGradient, ExtractValue,
                                       InitializeAutoDiff)
    rng = np.random.default_rng(RNG_SEED)
    q = random_q(mech, rng, 1)[0]
    q_ad = InitializeAutoDiff(q).ravel()
    l_ad = mech.lengths(q_ad)
    np.testing.assert_allclose(ExtractValue(l_ad).ravel(), mech.lengths(q),
                               atol=1e-15)
    np.testing.assert_allclose(ExtractGradient(l_ad), mech.jacobian(q),
                               atol=1e-14)
    # d(tau)/dq for fixed f versus finite differences of the float code.
    f = np.array([1000.0, -700.0])[:mech.num_dofs]
    tau_ad = mech.torques_from_forces(q_ad, f)
    np.testing.assert_allclose(
        ExtractGradient(tau_ad),
        fd_jacobian(lambda x: mech.torques_from_forces(x, f), q),
        rtol=1e-6, atol=1e-6)
    for fn, x in [(mech.forces_from_torques, f * 0.05),
                  (mech.joint_velocities_from_actuator_velocities, f * 1e-4)]:
        np.testing.assert_allclose(ExtractValue(fn(q_ad, x)).ravel(),
                                   fn(q, x), rtol=1e-12)


def test_leg_actuation_autodiff():
    from pydrake.autodiffutils import (ExtractGradient, ExtractValue,
                                       InitializeAutoDiff)
    act = mut.make_leg_actuation()
    q = 0.4 * act.q_lower + 0.6 * act.q_upper
    q_ad = InitializeAutoDiff(q).ravel()
    np.testing.assert_allclose(ExtractGradient(act.lengths(q_ad)),
                               act.jacobian(q), atol=1e-14)
    tau = np.linspace(-100, 100, 12)
    np.testing.assert_allclose(
        ExtractValue(act.forces_from_torques(q_ad, tau)).ravel(),
        act.forces_from_torques(q, tau), rtol=1e-12)


# -- Independent Drake oracle for the statics ---------------------------------

def _drake_generalized_forces(mech, q, f):
    """Generalized forces of the actuator point-force pairs, computed by an
    independent MultibodyPlant (universal joint = two revolute joints with
    a tiny cross body); also returns Drake's actuator lengths."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.tree import (MultibodyForces, RevoluteJoint,
                                        SpatialInertia)

    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia.SolidSphereWithMass(1.0, 0.1)
    tiny = SpatialInertia.SolidSphereWithMass(1e-3, 0.01)
    upper = plant.AddRigidBody("upper", inertia)
    plant.WeldFrames(plant.world_frame(), upper.body_frame(),
                     RigidTransform())
    if mech.num_dofs == 2:
        cross = plant.AddRigidBody("cross", tiny)
        lower = plant.AddRigidBody("lower", inertia)
        plant.AddJoint(RevoluteJoint(
            "j1", upper.body_frame(), cross.body_frame(),
            mut._unit(mech.params.first_axis)))
        plant.AddJoint(RevoluteJoint(
            "j2", cross.body_frame(), lower.body_frame(),
            mut._unit(mech.params.second_axis)))
        P = np.array(mech.params.attachment_points)
        R0 = np.array(mech.params.moment_arms)
    else:
        lower = plant.AddRigidBody("lower", inertia)
        plant.AddJoint(RevoluteJoint(
            "j1", upper.body_frame(), lower.body_frame(),
            mut._unit(mech.params.axis)))
        P = np.array([mech.params.attachment_point])
        R0 = np.array([mech.params.crank_point])
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    X_WL = lower.EvalPoseInWorld(ctx)
    X_WU = upper.EvalPoseInWorld(ctx)
    forces = MultibodyForces(plant)
    lengths = []
    for i in range(mech.num_dofs):
        p_W = X_WU @ P[i]
        r_W = X_WL @ R0[i]
        lengths.append(np.linalg.norm(r_W - p_W))
        n_W = (r_W - p_W) / lengths[-1]
        # Push the lower link at r_i; equal and opposite on the upper at p_i.
        lower.AddInForce(ctx, X_WL.rotation() @ R0[i],
                         SpatialForce(np.zeros(3), f[i] * n_W),
                         plant.world_frame(), forces)
        upper.AddInForce(ctx, X_WU.rotation() @ P[i],
                         SpatialForce(np.zeros(3), -f[i] * n_W),
                         plant.world_frame(), forces)
    tau = plant.CalcGeneralizedForces(ctx, forces)
    # Cross-check: with zero velocity, acceleration and gravity, inverse
    # dynamics is minus the applied generalized force.
    tau_id = plant.CalcInverseDynamics(ctx, np.zeros(mech.num_dofs), forces)
    np.testing.assert_allclose(tau_id, -tau, atol=1e-12)
    return tau, np.array(lengths)


@pytest.mark.parametrize("mech", [HIP, ANKLE, R_HIP, R_ANKLE, HIP_PITCH,
                                  KNEE], ids=lambda m: m.name)
def test_statics_match_independent_drake_model(mech):
    """tau = J^T f equals the plant's generalized forces of the actuator
    force pairs (1e-9), and the lengths agree."""
    rng = np.random.default_rng(RNG_SEED)
    for q in random_q(mech, rng, 5):
        f = rng.uniform(-2225, 2225, mech.num_dofs)
        tau_drake, l_drake = _drake_generalized_forces(mech, q, f)
        np.testing.assert_allclose(mech.lengths(q), l_drake, atol=1e-12)
        np.testing.assert_allclose(mech.torques_from_forces(q, f),
                                   tau_drake, rtol=1e-9, atol=1e-9)


# -- Bad input -----------------------------------------------------------------

def test_bad_input_raises_thor_input_error():
    act = mut.make_leg_actuation()
    with pytest.raises(ThorInputError, match=r"shape \(12,\)"):
        act.jacobian(np.zeros(11))
    with pytest.raises(ThorInputError, match="finite"):
        act.lengths(np.full(12, np.nan))
    with pytest.raises(ThorInputError, match="tau12.*finite"):
        act.forces_from_torques(np.zeros(12), np.full(12, np.inf))
    with pytest.raises(ThorInputError, match=r"l_hip q.*shape \(2,\)"):
        HIP.jacobian(np.zeros(3))
    with pytest.raises(ThorInputError, match="finite"):
        HIP.lengths([np.nan, 0.0])
    with pytest.raises(ThorInputError, match="numeric"):
        HIP.lengths(["a", "b"])
    with pytest.raises(ThorInputError, match=r"shape \(1,\)"):
        KNEE.lengths(0.3)
    with pytest.raises(ThorInputError, match="must cover"):
        mut.LegActuation(list(act.mechanisms[:6]))
    with pytest.raises(ThorInputError, match="axis"):
        dataclasses.replace(mut.LEFT_HIP_PARAMS, first_axis="w")
    # Integer input is accepted and converted.
    np.testing.assert_allclose(act.lengths(np.zeros(12, dtype=int)),
                               act.lengths(np.zeros(12)))
