"""The cinder-block walk (diagrams/cinder_blocks.yaml, Sec. 4.6, Fig. 4.7).

Fast checks of the layout (every foothold on one level, clear of the
block edges), of the lift-first swing against the block edges and of the
``swing_collisions`` metric on synthetic contact logs; one slow system
run of the scenario (a module fixture) for two tests: the walk, the swing
collisions and the true soles' clearance of the block edges; the Fig. 4.8
series (the DCM reference, the true DCM and the VRP reference against the
footholds).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from thor_drake import conventions as cv
from thor_drake.control import swing as mut
from thor_drake.control.step import Walk, transform_plan
from thor_drake.control.walk_metrics import swing_collisions
from thor_drake.control.wbc import WbcConfig
from thor_drake.model import SOLE_DEPTH
from thor_drake.planning.footsteps import (SOLE_HALF_WIDTH_M, SOLE_HEEL_X_M,
                                           SOLE_TOE_X_M, FootstepPlan)
from thor_drake.scenario import load_scenario
from thor_drake.world.terrain import CinderBlocks

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "diagrams" / "cinder_blocks.yaml"
#: Required clearance between the sole and a block edge (m) over the
#: middle 70% of a swing, and the foothold margin to a block edge (m).
CLEARANCE_M = 0.03
MIDDLE = (0.15, 0.85)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def plan(scenario):
    return FootstepPlan.load(Path(scenario.controller.behavior.plan))


def _rz(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _block_edges(block, step=0.002):
    """Points (K, 3) along the 12 edges of a block, 2 mm apart."""
    hx, hy = 0.5 * np.asarray(block.size_xy, float)
    R = _rz(math.radians(block.yaw_deg))
    c = np.array([*block.center_xy, 0.0])
    corners = np.array([[sx * hx, sy * hy, z] for z in (0.0, block.height)
                        for sx in (-1, 1) for sy in (-1, 1)])
    pts = []
    for i in range(8):
        for j in range(i + 1, 8):
            d = corners[j] - corners[i]
            if np.count_nonzero(np.abs(d) > 1e-12) != 1:
                continue      # not an edge
            n = max(int(np.linalg.norm(d) / step), 1)
            s = np.linspace(0.0, 1.0, n + 1)[:, None]
            pts.append(corners[i] + s * d)
    return (R @ np.vstack(pts).T).T + c


def _sole_distance(points, p, yaw):
    """Distance (m) from each point to the sole box (the sole frame at p,
    yaw: the corner rectangle, from the sole bottom up SOLE_DEPTH)."""
    local = (_rz(yaw).T @ (points - p).T).T
    lo = np.array([SOLE_HEEL_X_M, -SOLE_HALF_WIDTH_M, 0.0])
    hi = np.array([SOLE_TOE_X_M, SOLE_HALF_WIDTH_M, SOLE_DEPTH])
    out = np.maximum(np.maximum(lo - local, local - hi), 0.0)
    return np.linalg.norm(out, axis=1)


def _in_block(block, xy, margin):
    """Each xy (K, 2) inside the block's footprint by at least margin."""
    R = _rz(math.radians(block.yaw_deg))[0:2, 0:2]
    local = (R.T @ (np.asarray(xy) - block.center_xy).T).T
    half = 0.5 * np.asarray(block.size_xy) - margin
    return np.all(np.abs(local) <= half, axis=1)


def _sole_corners(pose):
    x, y, _, yaw = pose
    c = np.array([[SOLE_HEEL_X_M, -SOLE_HALF_WIDTH_M],
                  [SOLE_HEEL_X_M, SOLE_HALF_WIDTH_M],
                  [SOLE_TOE_X_M, -SOLE_HALF_WIDTH_M],
                  [SOLE_TOE_X_M, SOLE_HALF_WIDTH_M]])
    return (_rz(yaw)[0:2, 0:2] @ c.T).T + [x, y]


def _swings(plan, walk, lift_fraction=None):
    """The swing references the step behaviour builds for each step of
    the plan (lift-off from the previous foothold of that foot, the
    planned single support), with the scenario's swing settings."""
    feet = {"left": np.asarray(plan.initial_left_foot, float),
            "right": np.asarray(plan.initial_right_foot, float)}
    out = []
    for s in plan.steps:
        p0 = feet[s.foot]
        t0 = s.double_support_s
        out.append(mut.SwingTrajectory(
            t0=t0, t1=s.duration_s, p0=p0[0:3], p1=np.asarray(s.pose[0:3]),
            yaw0=float(p0[3]), yaw1=float(s.pose[3]),
            apex_m=s.swing_apex_m,
            touchdown_speed=walk.touchdown_speed_m_s,
            late_limit_m=walk.late_touchdown_limit_m,
            xy_fraction=walk.swing_xy_fraction,
            depth_m=walk.touchdown_depth_m,
            lift_fraction=(walk.swing_lift_fraction if lift_fraction is None
                           else lift_fraction)))
        feet[s.foot] = np.asarray(s.pose, float)
    return out


def _min_clearance(swing, blocks, n=400):
    """(smallest sole-to-edge distance over the middle 70% of the swing,
    smallest sole-to-block distance over the whole swing before the
    planned touchdown, both m)."""
    edges = np.vstack([_block_edges(b) for b in blocks])
    mid, anywhere = np.inf, np.inf
    for t in np.linspace(swing.t0, swing.t1, n):
        p, _, _, yaw, _, _ = swing(t)
        # The sole bottom may not go into a block top before it lands.
        frac = (t - swing.t0) / (swing.t1 - swing.t0)
        d = float(_sole_distance(edges, p, yaw).min())
        if MIDDLE[0] <= frac <= MIDDLE[1]:
            mid = min(mid, d)
        for b in blocks:
            over = _in_block(b, _sole_corners([*p[0:2], 0.0, yaw]), 0.0)
            if over.any() and frac < 0.9:
                anywhere = min(anywhere, p[2] - b.height)
    return mid, anywhere


def test_scenario_settings(scenario, plan):
    """The Sec. 4.6 settings are the scenario's own keys: 1.6 s steps
    with 0.32 s double support, a 3-step preview, the DCM gains 2.0 /
    0.3, the controller at 200 Hz, the CoM 0.85 m above the support foot,
    ideal actuation, blocks 0.075 and 0.15 m tall; the defaults other
    scenarios use are unchanged."""
    c = scenario.controller
    assert c.rate_hz == 200.0
    assert c.dcm_kp == [2.0, 2.0, 2.0] and c.dcm_ki == [0.3, 0.3, 0.3]
    assert c.behavior.preview_steps == 3
    assert c.behavior.toe_off is False and Walk().toe_off is True
    assert type(scenario.actuation).__name__ == "IdealActuation"
    assert isinstance(scenario.terrain, CinderBlocks)
    assert {b.height for b in scenario.terrain.blocks} == {0.075, 0.15}
    assert plan.single_support_com_height_m == 0.85
    assert all(s.duration_s == 1.6 and s.double_support_s == 0.32
               for s in plan.steps)
    d = WbcConfig()
    assert d.rate_hz == 150.0 and d.dcm_kp == [2.5, 2.5, 7.5]
    assert d.dcm_ki == [0.75, 0.75, 0.75]
    assert Walk().swing_lift_fraction == 0.0


def test_footholds_on_one_level_clear_of_edges(scenario, plan):
    """Every foothold's sole lies wholly on one block top (at its height)
    or wholly on the ground (z = 0), at least 3 cm from every block edge;
    the walk steps onto and off blocks of both heights."""
    blocks = scenario.terrain.blocks
    world = transform_plan(plan, (0.0, 0.0), 0.0, 0.0)
    levels = []
    for s in world.steps:
        corners = _sole_corners(s.pose)
        on = [b for b in blocks if _in_block(b, corners, CLEARANCE_M).all()]
        near = [b for b in blocks
                if _in_block(b, corners, -CLEARANCE_M).any()]
        if on:
            assert len(near) == 1 and near[0] is on[0], s
            assert s.pose[2] == pytest.approx(on[0].height), s
            levels.append(on[0].height)
        else:
            assert not near, s      # on the ground, 3 cm from every block
            assert s.pose[2] == 0.0, s
            levels.append(0.0)
    assert {0.0, 0.075, 0.15} <= set(levels)
    # A foot that leaves a block: the left foot's 0.075 m block.
    left = [z for s, z in zip(world.steps, levels) if s.foot == "left"]
    assert 0.075 in left[:-1] and left[-1] != 0.075


def test_lift_first_swing_clears_the_block_edges(scenario, plan):
    """With the scenario's lift-first swing every step's reference keeps
    3 cm from every block edge over the middle 70% of the swing and never
    enters a block; the default profile (apex at mid-swing, horizontal
    motion from lift-off) passes closer than that on the step up onto
    the 0.15 m block."""
    walk = scenario.controller.behavior
    blocks = scenario.terrain.blocks
    for i, sw in enumerate(_swings(plan, walk)):
        mid, above = _min_clearance(sw, blocks)
        assert mid >= CLEARANCE_M, (i, mid)
        assert above >= 0.0, (i, above)
    step_up = _swings(plan, walk, lift_fraction=0.0)[2]
    assert step_up.p1[2] == 0.15 and step_up.p0[2] == 0.0
    assert _min_clearance(step_up, blocks)[0] < CLEARANCE_M


def test_lift_first_profile():
    """Lift-first: straight up to the apex over lift_fraction (x, y and
    yaw at the lift-off values), horizontal at the apex height until
    xy_fraction, then the descent to depth_m below the foothold at the
    touchdown speed; continuous and smooth; lift_fraction 0 is the
    default profile unchanged."""
    args = dict(t0=0.0, t1=1.0, p0=np.array([0.0, 0.0, 0.0]),
                p1=np.array([0.4, 0.05, 0.15]), yaw0=0.0, yaw1=0.2,
                apex_m=0.05, touchdown_speed=0.075, late_limit_m=0.05,
                xy_fraction=0.75, depth_m=0.02)
    s = mut.SwingTrajectory(lift_fraction=0.25, **args)
    for t in np.linspace(0.0, 0.25, 11):
        p, v, _, y, _, _ = s(t)
        np.testing.assert_allclose(p[0:2], 0.0, atol=1e-12)
        assert y == pytest.approx(0.0, abs=1e-12)
    p, v = s(0.25)[0:2]
    assert p[2] == pytest.approx(0.2) and v[2] == pytest.approx(0.0)
    for t in np.linspace(0.25, 0.75, 11):
        assert s(t)[0][2] == pytest.approx(0.2)
    p, _, _, y, _, _ = s(0.75)
    np.testing.assert_allclose(p[0:2], [0.4, 0.05], atol=1e-12)
    assert y == pytest.approx(0.2)
    p, v, a = s(1.0)[0:3]
    assert p[2] == pytest.approx(0.13) and v[2] == pytest.approx(-0.075)
    assert a[2] == pytest.approx(0.0, abs=1e-9)
    h = 1e-6
    for t in np.linspace(0.0, 1.2, 241):
        p1, v1 = s(t)[0:2]
        np.testing.assert_allclose((s(t + h)[0] - p1) / h, v1, atol=1e-3)
    d = mut.SwingTrajectory(**args)
    z = mut.SwingTrajectory(lift_fraction=0.0, **args)
    for t in np.linspace(0.0, 1.2, 61):
        for u, w in zip(d(t), z(t)):
            np.testing.assert_array_equal(u, w)
    with pytest.raises(ValueError):
        mut.SwingTrajectory(lift_fraction=0.75, **args)


def test_bad_lift_fraction_is_an_input_error(capsys):
    from thor_drake.cli import main

    code = main(["run", str(SCENARIO), "--set",
                 "controller.behavior.swing_lift_fraction=0.7",
                 "--duration", "0"])
    assert code == 2
    assert "swing_lift_fraction" in capsys.readouterr().err


def test_swing_collisions_counts_contacts_before_the_touchdown_window():
    """Synthetic logs of one right-foot step, lift-off at 1 s, touchdown
    detected at 2 s: the chatter of the lift-off and the landing near the
    foothold do not count; a scuff in mid-swing, far from the foothold,
    does; a contact once the sole is within 2 cm of the foothold is the
    landing."""
    tf = np.round(np.arange(0.0, 3.0, 0.001), 6)
    tp = np.round(np.arange(0.0, 3.0, 0.01), 6)
    # The right sole moves from x = 0 to 0.4 between 1.2 and 1.8 s.
    x = np.interp(tp, [1.2, 1.8], [0.0, 0.4])
    p = np.zeros((2, len(tp), 2))
    p[1, :, 0] = x
    step = {"foot": "right", "lift_off_s": 1.0, "touchdown_s": 2.0,
            "planned_foothold": [0.4, 0.0, 0.15, 0.0]}

    def touching(*spans):
        c = np.zeros((2, len(tf)), bool)
        c[0] = True                      # the left foot stands
        c[1] = tf < 1.1                  # the right foot until lift-off
        c[1] |= (tf > 1.12) & (tf < 1.13)  # lift-off chatter
        c[1] |= tf >= 1.95                 # the landing
        for a, b in spans:
            c[1] |= (tf >= a) & (tf < b)
        return c

    steps = [dict(step)]
    assert swing_collisions(steps, tf, touching(), tp, p, 3.0) == 0
    assert steps[0]["swing_collisions"] == 0
    steps = [dict(step)]
    n = swing_collisions(steps, tf, touching((1.5, 1.52), (1.6, 1.61)),
                         tp, p, 3.0)
    assert n == 2 and steps[0]["swing_collisions"] == 2
    # Near the foothold (x >= 0.38 from about 1.77 s): the landing.
    steps = [dict(step)]
    assert swing_collisions(steps, tf, touching((1.85, 1.86)), tp, p,
                            3.0) == 0
    # A step that never lands counts up to the end of the run.
    steps = [dict(step, touchdown_s=None)]
    assert swing_collisions(steps, tf, touching((1.5, 1.52)), tp, p,
                            3.0) == 1


# ---------------------------------------------------------------------------
# The walk
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def walk(scenario):
    from thor_drake.run import run

    return run(scenario=scenario)


def _true_soles(result):
    """(times, [(p, yaw) of the left and right sole frames] per sample)
    from the true state log."""
    built, ctx = result.built, result.context
    plant, robot = built.info.plant, built.info.robot_instance
    log = built.loggers["state"].FindLog(ctx)
    pc = plant.CreateDefaultContext()
    bodies = [plant.GetBodyByName(cv.SOLE_BODIES[f], robot)
              for f in cv.FEET]
    out = []
    for x in log.data().T:
        plant.SetPositionsAndVelocities(pc, x)
        row = []
        for b in bodies:
            X = plant.EvalBodyPoseInWorld(pc, b)
            R = X.rotation().matrix()
            row.append((X.translation() - SOLE_DEPTH * R[:, 2],
                        math.atan2(R[1, 0], R[0, 0])))
        out.append(row)
    return log.sample_times(), out


@pytest.mark.slow
def test_cinder_block_walk(walk, scenario):
    """The walk: every step walked without a fall, the pelvis within 5 cm
    of the final stance, no contact of a swinging sole with the terrain
    before its touchdown window, the torque saturation reported; the true
    soles keep 3 cm from every block edge over the middle 70% of each
    swing."""
    m = walk.metrics
    assert not m["fell"], m["fell_reason"]
    assert m["steps_completed"] == m["steps_planned"] == 5, m["steps"]
    assert m["walk_mode_final"] == "final"
    assert m["qp_failures"] == 0
    assert m["final_position_error_m"] < 0.05
    assert m["swing_collisions"] == 0
    assert all(e["swing_collisions"] == 0 for e in m["steps"])
    assert isinstance(m["torque_saturation_ticks"], int)
    assert m["torque_saturation_ticks"] >= 0
    assert m["foothold_error_max_m"] < 0.02
    # Each landing is on its level (the foothold's block top or ground).
    for e in m["steps"]:
        assert e["foothold"][2] == pytest.approx(
            e["planned_foothold"][2], abs=0.005)
    # The true soles against the block edges.
    edges = np.vstack([_block_edges(b) for b in scenario.terrain.blocks])
    t, soles = _true_soles(walk)
    for e in m["steps"]:
        k = cv.FEET.index(e["foot"])
        t0, t1 = e["lift_off_s"], e["planned_touchdown_s"]
        lo, hi = (t0 + f * (t1 - t0) for f in MIDDLE)
        for i in np.flatnonzero((t >= lo) & (t <= hi)):
            p, yaw = soles[i][k]
            d = float(_sole_distance(edges, p, yaw).min())
            assert d >= CLEARANCE_M, (e["index"], float(t[i]), d)


@pytest.mark.slow
def test_cinder_block_dcm_and_vrp(walk, scenario, plan, tmp_path):
    """Fig. 4.8 from the same run: the reference VRP's x, y are the
    eCMP's and lie on the stance sole over the middle 70% of each single
    support; its z rides on the stance foothold: the steps after a
    replan with the same rise from the previous stance have the same
    profile above their stance sole, so the VRP climbs by the blocks'
    0.15 m (steps 2 and 5) and 0.075 m (steps 3 and 4); the reference and
    the true DCM sit the plan's 0.85 m above the stance sole over each
    single support; the true DCM tracks the reference within the run's
    dcm_error_max (the series are the metric's), below the walking
    acceptance of docs/walking.md (max < 60 mm, RMS < 20 mm)."""
    from thor_drake.control.walk_plots import (plot_dcm_vrp,
                                               stance_sole_height,
                                               walk_series)

    m = walk.metrics
    s = walk_series(walk)
    t, ts = s["t"], s["t_state"]
    h = plan.single_support_com_height_m
    assert s["com_height"] == h
    # On the DCM plan (to the last touchdown) the VRP is the eCMP raised.
    on_plan = t < m["steps"][-1]["touchdown_s"]
    np.testing.assert_allclose(s["vrp_ref"][0:2, on_plan],
                               s["ecmp"][0:2, on_plan], atol=1e-12)
    zs = stance_sole_height(s)
    profiles, levels = [], []
    for e in m["steps"]:
        k = 1 - cv.FEET.index(e["foot"])       # the stance foot
        lo, hi = e["lift_off_s"], e["touchdown_s"]
        ss = (ts >= lo) & (ts < hi)
        z_stance = float(np.median(s["soles"][k, 2, ss]))
        levels.append(z_stance)
        # The stance sole is the single-support stance of the series.
        assert np.nanmax(np.abs(zs[ss] - z_stance)) < 0.005, e["index"]
        # The VRP on the stance sole, middle 70% of the swing.
        a, b = (lo + f * (hi - lo) for f in MIDDLE)
        w = (t >= a) & (t <= b)
        j = np.minimum(np.searchsorted(ts, t[w]), len(ts) - 1)
        rel = s["vrp_ref"][0:2, w] - s["soles"][k, 0:2][:, j]
        assert np.all((rel[0] >= SOLE_HEEL_X_M) & (rel[0] <= SOLE_TOE_X_M)
                      & (np.abs(rel[1]) <= SOLE_HALF_WIDTH_M)), e["index"]
        # The DCM, reference and true, h above the stance sole.
        for key, tk in (("dcm_ref", t), ("dcm_true", ts)):
            sel = (tk >= lo) & (tk < hi)
            dz = float(np.median(s[key][2, sel])) - z_stance - h
            assert abs(dz) < 0.02, (e["index"], key, dz)
        # The VRP's height above the stance sole, 0.15-1.05 s after
        # lift-off (each single support lasts about 1.2 s).
        tau = lo + np.arange(0.15, 1.05, 0.01)
        profiles.append(np.interp(tau, t, s["vrp_ref"][2]) - z_stance)
    # The stance levels: ground, ground, the 0.075 m block, 0.15, 0.15.
    np.testing.assert_allclose(levels, [0.0, 0.0, 0.075, 0.15, 0.15],
                               atol=0.005)
    for i, j in ((1, 4), (2, 3)):
        assert np.abs(profiles[i] - profiles[j]).max() < 0.005, (i, j)
    # The VRP z itself climbs by the block heights with the footholds.
    tau = np.arange(0.15, 1.05, 0.01)
    vz = [np.interp(e["lift_off_s"] + tau, t, s["vrp_ref"][2])
          for e in m["steps"]]
    assert np.abs(vz[4] - vz[1] - 0.15).max() < 0.01
    assert np.abs(vz[3] - vz[2] - 0.075).max() < 0.01
    # Tracking: the true DCM against the reference (held).
    steady = ts >= scenario.metrics.settle_time_s
    j = np.searchsorted(t, ts, side="right") - 1
    err = np.linalg.norm(s["dcm_true"] - s["dcm_ref"][:, j], axis=0)
    assert np.all(err[steady] <= m["dcm_error_max_m"] + 1e-12)
    assert err[steady].max() == pytest.approx(m["dcm_error_max_m"],
                                              abs=1e-9)
    assert m["dcm_error_max_m"] < 0.06 and m["dcm_error_rms_m"] < 0.02
    out = plot_dcm_vrp(s, tmp_path / "fig4_8_dcm_vrp.png")
    assert out.stat().st_size > 1000
