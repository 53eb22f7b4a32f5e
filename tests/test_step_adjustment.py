"""The step-adjustment QP and the retargeted swing
(thor_drake/control/step_adjustment.py), without a simulation."""

import math

import numpy as np
import pytest

from thor_drake.control import step_adjustment as mut
from thor_drake.control.swing import SwingTrajectory

OMEGA = math.sqrt(9.81 / 0.80)
U0 = np.array([0.35, -0.095])          # the right (stance) sole's VRP
U_NOM = np.array([0.525, 0.095])       # the planned left foothold
B_NOM = np.array([-0.05, -0.06])       # the plan's touchdown DCM offset


def _on_plan_dcm(T):
    """The DCM now that reaches U_NOM + B_NOM in T with the VRP at U0."""
    return U0 + (U_NOM + B_NOM - U0) * math.exp(-OMEGA * T)


def _solve(xi, T=1.0, **kw):
    args = dict(xi=xi, u0=U0, u_nom=U_NOM, b_nom=B_NOM, omega=OMEGA,
                T_nom=T, T_min=0.4, stance_xy=U0, stance_yaw=0.0,
                swing_left=True)
    args.update(kw)
    return mut.solve_adjustment(**args)


def test_a_dcm_on_the_plan_keeps_the_planned_step():
    a = _solve(_on_plan_dcm(1.0))
    assert a.u == pytest.approx(U_NOM, abs=1e-6)
    assert a.T == pytest.approx(1.0, abs=1e-6)
    assert a.b == pytest.approx(B_NOM, abs=1e-6)


@pytest.mark.parametrize("push", [[0.03, 0.0], [-0.03, 0.0], [0.0, 0.02],
                                  [0.02, 0.02]])
def test_the_solution_lands_the_predicted_dcm_on_the_new_offset(push):
    """u + b is the DCM predicted at the new touchdown (the equality), the
    foothold moves with the push, and the swing is never longer than
    planned nor shorter than T_min."""
    xi = _on_plan_dcm(1.0) + np.array(push)
    a = _solve(xi)
    xi_td = mut.predicted_touchdown_dcm(xi, U0, OMEGA, a.T)
    assert a.u + a.b == pytest.approx(xi_td, abs=1e-6)
    assert 0.4 - 1e-9 <= a.T <= 1.0 + 1e-9
    move = a.u - U_NOM
    assert float(move @ np.array(push)) > 0.0


def test_a_large_push_shortens_the_swing_and_meets_the_limits():
    """5 cm forward with 1 s to go would carry the DCM 1.6 m past the
    plan: the QP takes the swing short and the foothold to the forward
    limit (0.45 m ahead of the stance sole, 0.30 m from the plan)."""
    a = _solve(_on_plan_dcm(1.0) + np.array([0.05, 0.0]))
    assert a.T < 0.7
    lim = mut.StepLimits()
    assert a.u[0] == pytest.approx(min(U0[0] + lim.max_forward_m,
                                       U_NOM[0] + lim.max_m), abs=1e-6)


@pytest.mark.parametrize("yaw", [0.0, 0.6, -1.2])
def test_the_foothold_never_crosses_the_stance_leg(yaw):
    """Pushed towards the stance side, the left foot stops at
    min_width_m from the stance sole (in its frame, whatever its yaw) and
    the rest goes into the DCM offset."""
    R = np.array([[math.cos(yaw), -math.sin(yaw)],
                  [math.sin(yaw), math.cos(yaw)]])
    u_nom = U0 + R @ (U_NOM - U0)
    b_nom = R @ B_NOM
    xi = U0 + (u_nom + b_nom - U0) * math.exp(-OMEGA) + R @ [0.0, -0.06]
    a = _solve(xi, u_nom=u_nom, b_nom=b_nom, stance_yaw=yaw)
    rel = R.T @ (a.u - U0)
    lim = mut.StepLimits()
    assert rel[1] >= lim.min_width_m - 1e-6
    assert -lim.max_backward_m - 1e-6 <= rel[0] <= lim.max_forward_m + 1e-6


def test_a_planned_foothold_far_outside_the_box_falls_back_to_the_box():
    """A planned foothold more than max_m outside the kinematic box (after
    earlier adjustments): the kinematic box alone decides."""
    a = _solve(_on_plan_dcm(1.0), u_nom=np.array([1.5, 0.095]))
    lim = mut.StepLimits()
    assert a.u[0] <= U0[0] + lim.max_forward_m + 1e-6
    assert 1.5 - a.u[0] > lim.max_m
    assert a.u + a.b == pytest.approx(
        mut.predicted_touchdown_dcm(_on_plan_dcm(1.0), U0, OMEGA, a.T),
        abs=1e-6)


def test_an_empty_box_is_a_value_error():
    """Limits with no room (a width range below zero length) leave no
    solution: ValueError naming the limits."""
    bad = mut.StepLimits(min_width_m=0.5, max_width_m=0.4)
    with pytest.raises(ValueError, match="step limits"):
        _solve(_on_plan_dcm(1.0), limits=bad)


RIGHT_SOLE = mut.sole_corners([U0[0] - 0.08, U0[1], 0.0, 0.0], -0.09, 0.16,
                              0.07)


def _touchdown_dcm(xi, v, T):
    return mut.predicted_touchdown_dcm(xi, v, OMEGA, T)


def _distance_to_segment(p, a, b):
    d = b - a
    s = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * d)))


def test_a_dcm_headed_for_the_new_foot_keeps_the_stance_vrp():
    u = np.array([0.80, 0.06])
    T = 0.4
    # The DCM now that reaches a point of the segment U0 -> u.
    goal = U0 + 0.9 * (u - U0)
    xi = U0 + (goal - U0) * math.exp(-OMEGA * T)
    v = mut.stance_vrp_shift(xi=xi, u0=U0, u=u, omega=OMEGA, T=T,
                             sole=RIGHT_SOLE)
    assert v == pytest.approx(U0, abs=1e-9)


def test_a_dcm_beside_the_line_moves_the_stance_vrp_towards_it():
    # A forward push during a left swing: the DCM runs ahead over the right
    # foot, beside the line from the stance to the new left foot.
    u = np.array([0.80, 0.06])
    T = 0.4
    xi = U0 + np.array([0.45, -0.015]) * math.exp(-OMEGA * T)
    before = _distance_to_segment(_touchdown_dcm(xi, U0, T), U0, u)
    v = mut.stance_vrp_shift(xi=xi, u0=U0, u=u, omega=OMEGA, T=T,
                             sole=RIGHT_SOLE, inset_m=0.02)
    after = _distance_to_segment(_touchdown_dcm(xi, v, T), U0, u)
    assert after < 0.5 * before
    # To the right of U0 (the side away from the new foot), inside the sole
    # less its inset.
    assert v[1] < U0[1]
    assert mut.support_margin(v, RIGHT_SOLE) >= 0.02 - 1e-9


def test_the_shifted_vrp_stops_at_the_sole_inset():
    u = np.array([0.80, 0.06])
    T = 0.3
    xi = U0 + np.array([0.45, -0.20]) * math.exp(-OMEGA * T)
    v = mut.stance_vrp_shift(xi=xi, u0=U0, u=u, omega=OMEGA, T=T,
                             sole=RIGHT_SOLE, inset_m=0.02)
    assert mut.support_margin(v, RIGHT_SOLE) == pytest.approx(0.02, abs=1e-9)
    # ... on the line from U0 towards the full shift: closer to the segment
    # than U0 would leave it.
    assert _distance_to_segment(_touchdown_dcm(xi, v, T), U0, u) < \
        _distance_to_segment(_touchdown_dcm(xi, U0, T), U0, u)


def test_nearest_in_hull_is_the_point_inside_else_on_the_nearest_edge():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert mut.nearest_in_hull([0.3, 0.4], square) == pytest.approx(
        [0.3, 0.4])
    assert mut.nearest_in_hull([2.0, 0.5], square) == pytest.approx(
        [1.0, 0.5])
    assert mut.nearest_in_hull([-1.0, -2.0], square) == pytest.approx(
        [0.0, 0.0])


def test_quintic_meets_its_end_conditions():
    x, v, a = mut._quintic_full(0.0, 0.0, 0.7, 0.1, -0.3, 2.0, 0.5, 0.2,
                                -1.0)
    assert (x, v, a) == pytest.approx((0.1, -0.3, 2.0))
    x, v, a = mut._quintic_full(0.7, 0.0, 0.7, 0.1, -0.3, 2.0, 0.5, 0.2,
                                -1.0)
    assert (x, v, a) == pytest.approx((0.5, 0.2, -1.0))
    # The derivative is the velocity (central difference).
    h = 1e-6
    xp = mut._quintic_full(0.3 + h, 0.0, 0.7, 0.1, -0.3, 2.0, 0.5, 0.2,
                           -1.0)[0]
    xm = mut._quintic_full(0.3 - h, 0.0, 0.7, 0.1, -0.3, 2.0, 0.5, 0.2,
                           -1.0)[0]
    v = mut._quintic_full(0.3, 0.0, 0.7, 0.1, -0.3, 2.0, 0.5, 0.2, -1.0)[1]
    assert (xp - xm) / (2 * h) == pytest.approx(v, rel=1e-6)


def _swing():
    return SwingTrajectory(t0=0.0, t1=2.0, p0=np.array([0.0, 0.095, 0.0]),
                           p1=np.array([0.35, 0.095, 0.0]), yaw0=0.0,
                           yaw1=0.1, apex_m=0.09, touchdown_speed=0.075,
                           late_limit_m=0.05, xy_fraction=0.8,
                           depth_m=0.005)


@pytest.mark.parametrize("t_a", [0.4, 1.0, 1.5])
def test_retargeted_swing_is_continuous_and_lands_on_the_new_foothold(t_a):
    """Position, velocity and acceleration (and yaw) are continuous at the
    retarget; at the new touchdown the reference is depth_m below the new
    foothold, descending at the touchdown speed; after it, the late
    descent stops at late_limit_m."""
    sw = _swing()
    p1 = np.array([0.55, 0.20, 0.0])
    r = mut.retarget(sw, t_a, p1, 0.1, t_a + 0.6)
    for a, b in zip(r(t_a), sw(t_a)):
        assert np.allclose(a, b, atol=1e-9)
    p, v, acc, yaw, _, _ = r(t_a + 0.6)
    assert p == pytest.approx([0.55, 0.20, -0.005], abs=1e-9)
    assert v == pytest.approx([0.0, 0.0, -0.075], abs=1e-9)
    assert yaw == pytest.approx(0.1)
    assert r(r.t_limit + 1.0)[0][2] == pytest.approx(-0.05)
    # Smooth in between: no velocity jump over a 1 ms grid.
    ts = np.arange(t_a, t_a + 0.6, 1e-3)
    vs = np.array([r(t)[1] for t in ts])
    assert np.max(np.abs(np.diff(vs, axis=0))) < 0.05


def test_an_early_retarget_still_clears_the_ground():
    """Retargeted while the foot is still rising (20 % of the swing), the
    foot goes up to the original apex before it comes down."""
    sw = _swing()
    r = mut.retarget(sw, 0.4, np.array([0.5, 0.1, 0.0]), 0.0, 1.2)
    zs = [r(t)[0][2] for t in np.linspace(0.4, 1.2, 81)]
    assert max(zs) == pytest.approx(sw.apex_z, abs=1e-6)


@pytest.mark.parametrize("key, value, named", [
    ("step_adjustment_threshold_m", "0.0", "step_adjustment_threshold_m"),
    ("step_adjustment_min_swing_s", "-1.0", "step_adjustment_min_swing_s"),
    ("step_adjustment_min_width_m", "0.5", "step_adjustment_max_width_m"),
    ("step_adjustment_double_support_s", "-0.1",
     "step_adjustment_double_support_s"),
    ("step_adjustment_tilt_rate_rad_s", "-1.0",
     "step_adjustment_tilt_rate_rad_s"),
    ("replan", "sometimes", "replan")])
def test_bad_step_adjustment_settings_name_the_key(key, value, named):
    from pathlib import Path

    from thor_drake.errors import ThorInputError
    from thor_drake.scenario import load_scenario

    walk = Path(__file__).resolve().parent.parent / "diagrams" / \
        "walk_cement.yaml"
    with pytest.raises(ThorInputError,
                       match=f"controller.behavior.{named} must be"):
        load_scenario(walk, overrides=[f"controller.behavior.{key}={value}"])


def test_step_adjustment_with_every_tick_replans_is_an_input_error():
    from pathlib import Path

    from thor_drake.errors import ThorInputError
    from thor_drake.scenario import load_scenario

    walk = Path(__file__).resolve().parent.parent / "diagrams" / \
        "walk_cement.yaml"
    with pytest.raises(ThorInputError, match="needs replan: touchdown"):
        load_scenario(walk, overrides=[
            "controller.behavior.step_adjustment=true",
            "controller.behavior.replan=every_tick"])


def test_sub_plan_cuts_the_first_double_support_and_keeps_the_swing():
    """sub_plan(double_support_s=...): step 0's double support is cut to
    it, its swing kept, every later step as much sooner; a value longer
    than the plan's changes nothing."""
    from pathlib import Path

    from thor_drake.control.step import sub_plan
    from thor_drake.planning.footsteps import FootstepPlan

    plan = FootstepPlan.load(Path(__file__).resolve().parent.parent /
                             "diagrams" / "plans" / "walk_cement.yaml")
    feet = (plan.initial_left_foot, plan.initial_right_foot)
    base = sub_plan(plan, 2, feet)
    cut = sub_plan(plan, 2, feet, double_support_s=0.2)
    a, b = base.steps[0], cut.steps[0]
    assert b.double_support_s == pytest.approx(0.2)
    assert b.duration_s - b.double_support_s == pytest.approx(
        a.duration_s - a.double_support_s)
    shift = a.double_support_s - 0.2
    for x, y in zip(base.steps[1:], cut.steps[1:]):
        assert y.start_s == pytest.approx(x.start_s - shift)
        assert y.duration_s == x.duration_s
    same = sub_plan(plan, 2, feet, double_support_s=5.0)
    assert [s.start_s for s in same.steps] == [s.start_s for s in base.steps]
    assert same.steps[0].double_support_s == a.double_support_s
