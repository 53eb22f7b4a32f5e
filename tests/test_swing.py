"""Swing-foot references and touchdown detection (control/swing.py)."""

import numpy as np
import pytest

from thor_drake.control import swing as mut


def _traj(**kw):
    args = dict(t0=1.0, t1=3.0, p0=np.array([0.0, 0.1, 0.0]),
                p1=np.array([0.35, 0.1, 0.05]), yaw0=0.0, yaw1=0.3,
                apex_m=0.09, touchdown_speed=0.075, late_limit_m=0.05,
                xy_fraction=0.8, depth_m=0.01)
    args.update(kw)
    return mut.SwingTrajectory(**args)


def test_swing_boundary_values():
    """Lift-off at rest at p0; apex at mid-swing above the higher foothold;
    at t1 the reference is depth_m below p1 descending at the touchdown
    speed; x, y and yaw reach the foothold at xy_fraction of the swing."""
    s = _traj()
    p, v, a, y, yd, _ = s(1.0)
    np.testing.assert_allclose(p, s.p0, atol=1e-12)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    assert y == pytest.approx(0.0)
    p, v, _, _, _, _ = s(2.0)
    assert p[2] == pytest.approx(0.05 + 0.09)
    assert v[2] == pytest.approx(0.0, abs=1e-12)
    p, v, a, y, yd, _ = s(3.0)
    assert p[2] == pytest.approx(0.05 - 0.01)
    assert v[2] == pytest.approx(-0.075)
    assert a[2] == pytest.approx(0.0, abs=1e-9)
    p, v, _, y, yd, _ = s(1.0 + 0.8 * 2.0)
    np.testing.assert_allclose(p[0:2], s.p1[0:2], atol=1e-12)
    assert y == pytest.approx(0.3) and yd == pytest.approx(0.0, abs=1e-12)


def test_swing_is_smooth():
    """Position and velocity are continuous (finite differences match the
    returned velocity within 1e-3 m/s) over the whole swing and after."""
    s = _traj()
    h = 1e-5
    for t in np.linspace(1.0, 3.5, 251):
        p1, v1 = s(t)[0:2]
        p2 = s(t + h)[0]
        np.testing.assert_allclose((p2 - p1) / h, v1, atol=1e-3)


def test_late_descent_stops_at_the_limit():
    """After t1 the reference keeps descending at the touchdown speed until
    it is late_limit_m below the foothold; t_limit is when it gets there."""
    s = _traj()
    assert s.t_limit == pytest.approx(3.0 + 0.04 / 0.075)
    p, v = s(3.2)[0:2]
    assert p[2] == pytest.approx(0.05 - 0.01 - 0.075 * 0.2)
    assert v[2] == pytest.approx(-0.075)
    p, v = s(10.0)[0:2]
    assert p[2] == pytest.approx(0.05 - 0.05)
    assert v[2] == 0.0


def _detector(**kw):
    args = dict(force_low_n=20.0, force_high_n=80.0, filter_ticks=2,
                min_swing_fraction=0.5, sole_x=(-0.09, 0.16), sole_y=0.07,
                depth=0.035)
    args.update(kw)
    return mut.TouchdownDetector(**args)


def _wrench(fz, cop=(0.035, 0.0), depth=0.035):
    """[torque; force] at the sensor for a vertical force fz at the CoP
    (x, y) on the sole bottom."""
    x, y = cop
    # Moment about the sensor of f = (0, 0, fz) at r = (x, y, -depth).
    return np.array([y * fz, -x * fz, 0.0, 0.0, 0.0, fz])


def test_cop_in_sole_inverts_the_wrench():
    w = _wrench(300.0, cop=(0.1, -0.03))
    np.testing.assert_allclose(mut.cop_in_sole(w, 0.035), [0.1, -0.03])
    assert mut.cop_in_sole(_wrench(-5.0), 0.035) is None


def test_detector_thresholds_cop_and_glitch_filter():
    d = _detector()
    base = _wrench(-6.9, cop=(0.035, 0.0))     # the sole hanging
    # Low threshold with the CoP inside the sole, relative to the air
    # baseline: 25 N above the baseline counts, 15 N does not.
    assert d.contact(base + _wrench(25.0), base)
    assert not d.contact(base + _wrench(15.0), base)
    # Above the low threshold but the CoP outside the sole: no.
    assert not d.contact(_wrench(50.0, cop=(0.3, 0.0)))
    # Above the high threshold the CoP does not matter.
    assert d.contact(_wrench(100.0, cop=(0.3, 0.0)))
    # NaN never counts.
    assert not d.contact(np.full(6, np.nan))
    # Glitch filter: one tick is not enough; two consecutive ticks are.
    c, hit = d.step(0, _wrench(100.0), 0.7)
    assert (c, hit) == (1, False)
    c, hit = d.step(c, _wrench(0.0), 0.7)
    assert (c, hit) == (0, False)
    c, hit = d.step(c, _wrench(100.0), 0.7)
    c, hit = d.step(c, _wrench(100.0), 0.7)
    assert hit
    # Contact in the first half of the swing is ignored.
    c, hit = d.step(5, _wrench(500.0), 0.3)
    assert (c, hit) == (0, False)


def test_detector_low_threshold_override_raises_both_thresholds():
    d = _detector()
    base = _wrench(-6.9, cop=(0.035, 0.0))
    assert d.contact(base + _wrench(25.0), base)
    assert not d.contact(base + _wrench(25.0), base, low_n=30.0)
    assert d.contact(base + _wrench(35.0), base, low_n=30.0)
    # An override below the configured low threshold changes nothing.
    assert not d.contact(base + _wrench(15.0), base, low_n=5.0)
    # The high threshold (CoP not checked) is at least the low one.
    assert d.contact(_wrench(100.0, cop=(0.3, 0.0)))
    assert not d.contact(_wrench(100.0, cop=(0.3, 0.0)), low_n=120.0)
    c, hit = d.step(1, base + _wrench(25.0), 0.7, base, low_n=30.0)
    assert (c, hit) == (0, False)
