"""State estimator (Sec. 3.6.2): eq. 3.27 kinematics, eqs. 3.28-3.29."""

import math

import numpy as np
import pytest

from thor_drake.control import wbc
from thor_drake.estimation import state_estimator as mut


@pytest.fixture(scope="module")
def cm():
    return wbc.ControllerModel()


def test_steady_state_gain_solves_the_riccati_equation():
    for Q, R in ((1e-4, 1e-3), (1.0, 1e-2), (1e-6, 1.0)):
        K = mut.steady_state_gain(Q, R)
        P = K * R / (1 - K)                 # from K = P / (P + R)
        assert abs(P * P - Q * P - Q * R) <= 1e-12 * max(1.0, P * P)
        assert 0 < K < 1
    assert mut.steady_state_gain(1.0, 0.0) == 1.0
    # More measurement noise -> smaller gain.
    assert mut.steady_state_gain(1e-4, 1e-1) < mut.steady_state_gain(
        1e-4, 1e-3)


def test_kalman_step_is_exact_for_consistent_data():
    """With y = v^- + dT/2 u (the eq. 3.28 measurement model) there is no
    innovation: the filter integrates u exactly."""
    dt, K = 0.002, 0.4
    v, v_true = 0.0, 0.0
    for k in range(100):
        u = math.sin(0.1 * k)
        v_true += dt * u
        v = mut.kalman_step(v, u, v_true + 0.5 * dt * u, dt, K)
    assert abs(v - v_true) < 1e-12


def test_kalman_noise_variance_matches_closed_form():
    """Zero process noise, white measurement noise of variance R: the
    error e_k = (1 - K) e_{k-1} + K n_k has variance K R / (2 - K)."""
    rng = np.random.default_rng(0)
    dt, R = 0.002, 0.01
    K = mut.steady_state_gain(1e-4, R)
    n = rng.normal(scale=math.sqrt(R), size=200000)
    e, errs = 0.0, []
    for nk in n:
        e = mut.kalman_step(e, 0.0, nk, dt, K)
        errs.append(e)
    var = np.var(errs[1000:])
    expected = K * R / (2 - K)
    assert abs(var - expected) <= 0.03 * expected
    assert var < 0.5 * R               # it does filter


def _random_pose(rng):
    from pydrake.math import RollPitchYaw

    R = RollPitchYaw(0.1 * rng.normal(size=3)).ToRotationMatrix().matrix()
    return R, rng.normal(size=3)


def test_pelvis_position_from_anchors_eq_3_27(cm):
    """With the anchors at the true corner positions, eq. 3.27 returns the
    true pelvis position for any posture and orientation."""
    from pydrake.math import RigidTransform, RotationMatrix

    rng = np.random.default_rng(1)
    est = mut.StateEstimator(config=mut.KalmanEstimator(),
                             controller_model=cm)
    p, ctx = cm.plant, cm.plant.CreateDefaultContext()
    for _ in range(5):
        q = rng.uniform(cm.lower, cm.upper)
        R, pos = _random_pose(rng)
        q_full = p.GetPositions(ctx)
        q_full[cm.qi] = q
        p.SetPositions(ctx, q_full)
        p.SetFreeBodyPose(ctx, cm.pelvis,
                          RigidTransform(RotationMatrix(R), pos))
        anchors = []
        for k in range(2):
            X = cm.sole_body[k].CalcPoseInWorld(ctx)
            anchors.append((X.rotation().matrix() @ wbc.SOLE_CORNERS).T
                           + X.translation())
        anchors = np.vstack(anchors)
        p_P, _ = est._corners_in_pelvis(q)
        for active in ([1, 1], [0, 1], [1, 0]):
            got = est._pelvis_from_anchors(anchors, p_P @ R.T, active,
                                           np.zeros(3))
            np.testing.assert_allclose(got, pos, atol=1e-12)
        # A wrong orientation gives a wrong position (test can fail).
        bad = est._pelvis_from_anchors(anchors, p_P, [1, 1], np.zeros(3))
        assert np.linalg.norm(bad - pos) > 1e-3


def test_pelvis_velocity_from_contacts(cm):
    """Velocities that keep the contact corners at rest: the kinematic
    pelvis velocity equals the true one."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.tree import JacobianWrtVariable
    import scipy.linalg

    rng = np.random.default_rng(2)
    est = mut.StateEstimator(config=mut.KalmanEstimator(),
                             controller_model=cm)
    p, ctx = cm.plant, cm.plant.CreateDefaultContext()
    x0 = cm.default_state()
    p.SetPositionsAndVelocities(ctx, x0)
    R, pos = _random_pose(rng)
    p.SetFreeBodyPose(ctx, cm.pelvis, RigidTransform(RotationMatrix(R), pos))
    # Right foot at rest: v in the null space of its corner Jacobian.
    J = p.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, cm.sole_body[1], wbc.SOLE_CORNERS,
        p.world_frame(), p.world_frame())
    N = scipy.linalg.null_space(J)
    v = N @ rng.normal(size=N.shape[1])
    assert np.linalg.norm(v[3:6]) > 1e-3
    q = x0[cm.qi]
    p_P, J_P = est._corners_in_pelvis(q)
    got = mut.pelvis_velocity_from_contacts(
        v[0:3], (p_P @ R.T)[4:], R, J_P[12:], v[cm.vi])
    np.testing.assert_allclose(got, v[3:6], atol=1e-10)


def test_attitude_filter_converges_and_smooths():
    from pydrake.math import RollPitchYaw

    rng = np.random.default_rng(3)
    R_true = RollPitchYaw(0.05, -0.03, 0.2).ToRotationMatrix().matrix()
    R = np.eye(3)
    dt, alpha = 0.002, 1 - math.exp(-2 * math.pi * 0.5 * 0.002)
    errs = []
    for k in range(5000):
        noise = RollPitchYaw(0.0087 * rng.normal(size=3)).ToRotationMatrix()
        R = mut.attitude_filter_step(R, np.zeros(3), noise.matrix() @ R_true,
                                     dt, alpha)
        errs.append(np.linalg.norm(
            __import__("thor_drake.control.tasks", fromlist=["x"])
            .rotation_error(R_true, R)))
    assert np.mean(errs[-1000:]) < 0.0087 / 5


def test_estimator_system_at_rest(cm):
    """Noise-free sensors of a robot standing at the start pose: the
    estimate equals the true state (positions 1e-3 with the 15-bit
    quantization, velocities ~0)."""
    from pydrake.systems.analysis import Simulator

    from thor_drake import model

    est = mut.StateEstimator(config=mut.KalmanEstimator(),
                             controller_model=cm, xy=(0.3, -0.2))
    ctx = est.CreateDefaultContext()
    x_true = cm.default_state()
    x_true[cm.base_q + 4:cm.base_q + 6] += [0.3, -0.2]
    res = 2 * np.pi / 2 ** 15
    q_meas = np.round(x_true[cm.qi] / res) * res
    est.GetInputPort("joint_position_measured").FixValue(ctx, q_meas)
    est.GetInputPort("joint_velocity_estimated").FixValue(ctx, np.zeros(30))
    est.GetInputPort("imu_orientation").FixValue(ctx, [1.0, 0, 0, 0])
    est.GetInputPort("imu_angular_velocity").FixValue(ctx, np.zeros(3))
    est.GetInputPort("support_state").FixValue(ctx, [1.0, 1.0])
    est.GetInputPort("qdd_optimized").FixValue(ctx, np.zeros(36))
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.05)
    x = est.GetOutputPort("state_estimated").Eval(ctx)
    np.testing.assert_allclose(x[:cm.nq], x_true[:cm.nq], atol=1e-3)
    np.testing.assert_allclose(x[cm.nq:], 0.0, atol=1e-9)
    assert model.nominal_joint_positions().shape == (30,)


def _fixed_estimator(cm, config):
    """The estimator with noise-free sensors of the robot at its start
    pose, both soles carrying 300 N."""
    est = mut.StateEstimator(config=config, controller_model=cm)
    ctx = est.CreateDefaultContext()
    x_true = cm.default_state()
    est.GetInputPort("joint_position_measured").FixValue(ctx, x_true[cm.qi])
    for name, n in (("joint_velocity_estimated", 30),
                    ("imu_angular_velocity", 3), ("qdd_optimized", 36)):
        est.GetInputPort(name).FixValue(ctx, np.zeros(n))
    est.GetInputPort("imu_orientation").FixValue(ctx, [1.0, 0, 0, 0])
    est.GetInputPort("support_state").FixValue(ctx, [1.0, 1.0])
    for f in ("left", "right"):
        est.GetInputPort(f"foot_wrench_{f}").FixValue(
            ctx, [0, 0, 0, 0, 0, 300.0])
    return est, ctx, x_true


def test_estimator_nan_injection(cm):
    from pydrake.systems.analysis import Simulator

    est, ctx, _ = _fixed_estimator(
        cm, mut.KalmanEstimator(inject_nan_at_s=0.01))
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.011)
    assert np.isnan(est.GetOutputPort("state_estimated").Eval(ctx)).any()
    # The NaN lasts one 150 Hz controller period, 4 estimator ticks.
    sim.AdvanceTo(0.017)
    assert np.isnan(est.GetOutputPort("state_estimated").Eval(ctx)).any()
    sim.AdvanceTo(0.019)
    assert np.all(np.isfinite(est.GetOutputPort("state_estimated").Eval(
        ctx)))




@pytest.mark.parametrize("gate", [True, False])
def test_rebounding_sole_is_latched_where_it_lands(cm, gate):
    """A sole the behaviour counts as in contact rebounds (its F/T force
    drops to zero) and comes down elsewhere: with the force gate the
    estimate holds on the other foot meanwhile and latches the sole where
    it lands, so the pelvis estimate stays true; without the gate the sole
    keeps its old anchors and the estimate moves by half the offset."""
    from pydrake.systems.analysis import Simulator

    cfg = mut.KalmanEstimator(contact_force_on_n=50.0 if gate else 0.0)
    est, ctx, x_true = _fixed_estimator(cm, cfg)
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.02)
    pelvis = slice(cm.base_q + 4, cm.base_q + 7)
    x = est.GetOutputPort("state_estimated").Eval(ctx)
    np.testing.assert_allclose(x[pelvis], x_true[pelvis], atol=1e-9)
    # Rebound: no load on the left sole while its leg moves (the sole
    # lands ~1 cm away, still level: hip, knee and ankle pitch changes
    # that sum to zero).
    est.GetInputPort("foot_wrench_left").FixValue(ctx, np.zeros(6))
    q = x_true[cm.qi].copy()
    from thor_drake import conventions as cv

    for name, dq in (("l_hip_pitch", -0.02), ("l_knee_pitch", 0.03),
                     ("l_ankle_pitch", -0.01)):
        q[cv.CONTROLLED_JOINTS.index(name)] += dq
    est.GetInputPort("joint_position_measured").FixValue(ctx, q)
    sim.AdvanceTo(0.04)
    est.GetInputPort("foot_wrench_left").FixValue(
        ctx, [0, 0, 0, 0, 0, 300.0])
    sim.AdvanceTo(0.06)
    x = est.GetOutputPort("state_estimated").Eval(ctx)
    err = np.linalg.norm(x[pelvis] - x_true[pelvis])
    if gate:
        assert err < 1e-9
    else:
        assert err > 2e-3


def test_force_gate_hysteresis_and_fallback(cm):
    est, ctx, _ = _fixed_estimator(cm, mut.KalmanEstimator(
        contact_force_on_n=50.0, contact_force_off_n=20.0))
    g = est._force_gate
    need = est._rest_ticks                # 10 ticks of 2 ms
    for fz, prev, count, want in (
            (60.0, 0, need - 1, True), (60.0, 0, need - 2, False),
            (40.0, 0, need, False), (40.0, 1, 0, True), (19.0, 1, 0, False),
            (float("nan"), 1, 0, False)):
        est.GetInputPort("foot_wrench_left").FixValue(
            ctx, [0, 0, 0, 0, 0, fz])
        on, _ = g(ctx, [prev, 1], counts=[count, 0, count, 0])
        assert bool(on[0]) is want, (fz, prev, count)
    # A sole that turns does not count up.
    est.GetInputPort("foot_wrench_left").FixValue(
        ctx, [0, 0, 0, 0, 0, 60.0])
    on, counts = g(ctx, [0, 1], still=[False, True],
                   counts=[need - 1, 0, need - 1, 0])
    assert not on[0] and counts[0] == 0 and counts[2] == need
    # ... until it has been loaded for rest_timeout_s.
    late = est._timeout_ticks - 1
    on, _ = g(ctx, [0, 1], still=[False, True], counts=[0, 0, late, 0])
    assert on[0]
    # Gate off: every foot passes whatever its force.
    est2, ctx2, _ = _fixed_estimator(cm, mut.KalmanEstimator(
        contact_force_on_n=0.0))
    est2.GetInputPort("foot_wrench_left").FixValue(ctx2, np.zeros(6))
    assert est2._force_gate(ctx2, [0, 0])[0].all()


def test_level_latch_gives_the_sole_its_lowest_height():
    p_rel = np.array([[-0.09, -0.07, -0.8], [-0.09, 0.07, -0.8],
                      [0.16, -0.07, -0.796], [0.16, 0.07, -0.796]])
    pelvis = np.array([0.1, 0.0, 0.8])
    flat = mut.latch_corners(pelvis, p_rel, level_max=0.01)
    np.testing.assert_allclose(flat[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(flat[:, :2], (pelvis + p_rel)[:, :2])
    # Off, or a sole more tilted than the limit: latched as it is.
    for level_max in (0.0, 0.003):
        raw = mut.latch_corners(pelvis, p_rel, level_max=level_max)
        np.testing.assert_allclose(raw, pelvis + p_rel)


@pytest.mark.parametrize("key, value", [
    ("contact_force_on_n", -1.0), ("contact_force_off_n", float("nan")),
    ("contact_force_off_n", 60.0), ("level_latch_max_m", -0.01),
    ("rest_rate_rad_s", -1.0), ("rest_filter_s", 0.0),
    ("rest_timeout_s", 0.0)])
def test_bad_force_gate_settings_are_input_errors(key, value):
    from thor_drake.errors import ThorInputError

    cfg = mut.KalmanEstimator(**{key: value})
    with pytest.raises(ThorInputError, match=key):
        mut.validate_fault_injection(cfg)


def test_turning_sole_enters_the_estimate_once_at_rest(cm):
    """A loaded sole that still turns (a toe-first landing whose heel comes
    down) stays out of eq. 3.27 until it has stopped, and is latched
    then."""
    from pydrake.systems.analysis import Simulator

    from thor_drake import conventions as cv

    est, ctx, x_true = _fixed_estimator(cm, mut.KalmanEstimator())
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.02)
    est.GetInputPort("foot_wrench_left").FixValue(ctx, np.zeros(6))
    sim.AdvanceTo(0.03)
    flags = lambda: ctx.get_discrete_state(est._flags).get_value()  # noqa
    assert flags()[3] == 0.0
    est.GetInputPort("foot_wrench_left").FixValue(
        ctx, [0, 0, 0, 0, 0, 300.0])
    q = x_true[cm.qi].copy()
    i = cv.CONTROLLED_JOINTS.index("l_ankle_pitch")
    t = 0.03
    for _ in range(30):                 # 0.5 rad/s for 60 ms
        q[i] += 0.5 * 0.002
        est.GetInputPort("joint_position_measured").FixValue(ctx, q)
        t += 0.002
        sim.AdvanceTo(t)
        assert flags()[3] == 0.0, t
    sim.AdvanceTo(t + 0.2)              # at rest: in
    assert flags()[3] == 1.0
    # Without the rest check it enters at once.
    est2, ctx2, _ = _fixed_estimator(cm, mut.KalmanEstimator(
        rest_rate_rad_s=0.0))
    sim2 = Simulator(est2, ctx2)
    sim2.AdvanceTo(0.02)
    est2.GetInputPort("foot_wrench_left").FixValue(ctx2, np.zeros(6))
    sim2.AdvanceTo(0.03)
    est2.GetInputPort("foot_wrench_left").FixValue(
        ctx2, [0, 0, 0, 0, 0, 300.0])
    q2 = x_true[cm.qi].copy()
    q2[i] += 0.002
    est2.GetInputPort("joint_position_measured").FixValue(ctx2, q2)
    sim2.AdvanceTo(0.036)
    assert ctx2.get_discrete_state(est2._flags).get_value()[3] == 1.0


def test_sole_normals_are_the_unit_normals_of_the_corner_planes():
    from pydrake.math import RollPitchYaw

    from thor_drake.model import SOLE_CORNERS

    rng = np.random.default_rng(4)
    R = RollPitchYaw(0.2, -0.3, 1.0).ToRotationMatrix().matrix()
    left = (R @ SOLE_CORNERS).T + rng.normal(size=3)
    right = SOLE_CORNERS.T + rng.normal(size=3)     # level
    n = mut.sole_normals(np.vstack([left, right]))
    np.testing.assert_allclose(n[0:3], R[:, 2], atol=1e-12)
    np.testing.assert_allclose(n[3:6], [0.0, 0.0, 1.0], atol=1e-12)
