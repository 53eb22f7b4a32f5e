"""Tests of thor_drake.world.terrain: each checks the property that defines
a terrain, against a closed form where one exists.

Until the THOR model lands, the "standing robot" is a proxy built here: a
free 60 kg rigid body (humanoid-like inertia, CoM 0.9 m above the soles) on
two 0.25 x 0.14 m feet 0.2 m apart laterally, each with 4 radius-0.01 m
corner spheres.  The plant is discrete SAP, dt = 1e-3, point contact, as
the station uses.  Foot spheres carry ``FOOT`` and the terrain is solved
for the pair (``add_terrain(..., foot=FOOT)``), so the configured values
are the pair's values and closed forms apply directly.
"""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (AddMultibodyPlant,
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import thor_drake.world.terrain as mut
from thor_drake.errors import ThorInputError

G = 9.81
ROBOT_MASS = 60.0
SOLE = (0.25, 0.14)
SPHERE_R = 0.01
FEET_Y = (0.1, -0.1)
FOOT = mut.FootMaterial(friction=1.0, point_stiffness=1e9,
                        relaxation_time=0.0, hunt_crossley_dissipation=0.0)


def _foot_props(friction=FOOT.friction):
    return mut.make_proximity_properties(dict(
        friction=friction, point_stiffness=FOOT.point_stiffness,
        relaxation_time=FOOT.relaxation_time,
        hunt_crossley_dissipation=FOOT.hunt_crossley_dissipation))


def _add_sole_spheres(plant, body, center_B, name):
    props = _foot_props()
    for i, sx in enumerate((1, -1)):
        for j, sy in enumerate((1, -1)):
            p = [center_B[0] + sx * SOLE[0] / 2,
                 center_B[1] + sy * SOLE[1] / 2,
                 center_B[2] + SPHERE_R]
            plant.RegisterCollisionGeometry(
                body, RigidTransform(p), Sphere(SPHERE_R),
                f"{name}_{i}{j}", props)


def add_standing_proxy(plant, name="proxy"):
    """60 kg body, frame origin midway between the soles, CoM 0.9 m up."""
    # Solid 0.3 x 0.45 x 1.6 m box: Ixx 13.8, Iyy 13.3, Izz 1.5 kg m^2.
    G_Bo = UnitInertia.SolidBox(0.3, 0.45, 1.6).ShiftFromCenterOfMass(
        [0, 0, -0.9])
    M = SpatialInertia(ROBOT_MASS, [0, 0, 0.9], G_Bo)
    body = plant.AddRigidBody(name, plant.AddModelInstance(name), M)
    for y in FEET_Y:
        _add_sole_spheres(plant, body, [0, y, 0], f"{name}_{y:+.1f}")
    return body


def add_foot_proxy(plant, mass, name="foot"):
    """A single 0.25 x 0.14 x 0.08 m foot, origin at the sole centre."""
    M = SpatialInertia(mass, [0, 0, 0.04],
                       UnitInertia.SolidBox(*SOLE, 0.08).ShiftFromCenterOfMass(
                           [0, 0, -0.04]))
    body = plant.AddRigidBody(name, plant.AddModelInstance(name), M)
    _add_sole_spheres(plant, body, [0, 0, 0], name)
    return body


def add_ball(plant, name, radius=0.05, mass=1.0):
    body = plant.AddRigidBody(
        name, plant.AddModelInstance(name),
        SpatialInertia.SolidSphereWithMass(mass, radius))
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(radius),
                                    name, _foot_props())
    return body


class Rig:
    """Plant + terrain + proxies, finalized into a simulator."""

    def __init__(self, config, add_bodies, *, seed=0, foot=FOOT,
                 approximation="sap"):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=1e-3, contact_model="point",
                                 discrete_contact_approximation=approximation),
            builder)
        self.info = mut.add_terrain(self.plant, self.scene_graph, config,
                                    random_seed=seed, foot=foot)
        self.bodies = add_bodies(self.plant)
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(
            self.context)

    def place(self, body, X_WB):
        self.plant.SetFreeBodyPose(self.plant_context, body, X_WB)

    def pose(self, body):
        return self.plant.EvalBodyPoseInWorld(self.plant_context, body)

    def advance(self, t):
        self.simulator.AdvanceTo(t)

    def contact_force_on(self, body):
        """Sum of point-contact forces on ``body`` [N], world frame."""
        results = self.plant.get_contact_results_output_port().Eval(
            self.plant_context)
        f = np.zeros(3)
        for i in range(results.num_point_pair_contacts()):
            c = results.point_pair_contact_info(i)
            if c.bodyB_index() == body.index():
                f += c.contact_force()
            elif c.bodyA_index() == body.index():
                f -= c.contact_force()
        return f

    def contact_geometry_names(self, body):
        results = self.plant.get_contact_results_output_port().Eval(
            self.plant_context)
        inspector = self.scene_graph.model_inspector()
        names = []
        for i in range(results.num_point_pair_contacts()):
            c = results.point_pair_contact_info(i)
            if body.index() in (c.bodyA_index(), c.bodyB_index()):
                pair = c.point_pair()
                names += [inspector.GetName(pair.id_A),
                          inspector.GetName(pair.id_B)]
        return names


def stand(config, t=1.0, approximation="sap"):
    """Standing proxy at rest on ``config``; returns (sinkage, sum_f)."""
    rig = Rig(config, add_standing_proxy, approximation=approximation)
    body = rig.bodies
    rig.place(body, RigidTransform([0, 0, 0]))
    rig.advance(t)
    z = rig.pose(body).translation()[2]
    return -z, rig.contact_force_on(body), rig


# --------------------------------------------------------------------------
# Cement and grass.
# --------------------------------------------------------------------------

@pytest.mark.parametrize("approximation", ["sap", "lagged"])
def test_grass_sinks_more_than_cement_and_supports_weight(approximation):
    """Grass sinks > 5 mm and > 5x cement; both carry m g within 1%.

    Closed form: each of the 8 spheres carries m g / 8, so the static
    sinkage is m g / (8 k) (7.36 mm on grass, 7.4 um on cement).  Run with
    "sap" (relaxation_time) and "lagged" (hunt_crossley_dissipation).
    """
    weight = ROBOT_MASS * G
    sink_c, f_c, _ = stand(mut.Cement(), approximation=approximation)
    sink_g, f_g, _ = stand(mut.Grass(), approximation=approximation)
    for sink, f, cfg in ((sink_c, f_c, mut.Cement()),
                         (sink_g, f_g, mut.Grass())):
        assert f[2] == pytest.approx(weight, rel=0.01), cfg
        assert np.linalg.norm(f[:2]) < 1e-3 * weight
        expected = weight / (8 * cfg.point_stiffness)
        assert sink == pytest.approx(expected, rel=0.02), cfg
    assert sink_g > 5e-3
    assert sink_g > 5 * sink_c


def test_pair_material_is_what_makes_grass_soft():
    """Without ``foot=``, the terrain's k is combined in series with the
    foot's: a foot as soft as the grass halves the pair stiffness and
    doubles the sinkage (negative cross-check of terrain_material)."""
    soft_foot = dataclasses.replace(FOOT, point_stiffness=1e4)
    mat = mut.terrain_material(mut.Grass(), None)
    assert mat["point_stiffness"] == mut.Grass().point_stiffness
    pair = mut.combined_stiffness(soft_foot.point_stiffness,
                                  mat["point_stiffness"])
    assert pair == pytest.approx(0.5 * mut.Grass().point_stiffness)
    solved = mut.terrain_material(mut.Grass(), FOOT)
    assert mut.combined_stiffness(FOOT.point_stiffness,
                                  solved["point_stiffness"]) == pytest.approx(
        mut.Grass().point_stiffness)
    assert mut.combined_friction(FOOT.friction, solved["friction"]) == \
        pytest.approx(mut.Grass().friction)
    with pytest.raises(ThorInputError, match="Grass.point_stiffness"):
        mut.terrain_material(mut.Grass(), soft_foot)


# --------------------------------------------------------------------------
# Slope (ship deck).
# --------------------------------------------------------------------------

SLOPE_BLOCK_MASS = 10.0


def _slide(mu, t_end=1.0):
    cfg = mut.Slope(angle_deg=5.0, friction=mu)
    rig = Rig(cfg, lambda p: add_foot_proxy(p, SLOPE_BLOCK_MASS, "block"))
    R_WD = mut.slope_rotation(cfg)
    # Sitting on the deck, pre-loaded by its static sinkage.
    sink = SLOPE_BLOCK_MASS * G * math.cos(math.radians(5)) / (
        4 * cfg.point_stiffness)
    rig.place(rig.bodies, RigidTransform(R_WD, R_WD @ [0, 0, -sink]))
    uphill = R_WD.col(0)
    p0 = rig.pose(rig.bodies).translation().copy()
    out = []
    for t in (0.5 * t_end, t_end):
        rig.advance(t)
        out.append(-(rig.pose(rig.bodies).translation() - p0) @ uphill)
    return out


def test_deck_block_slides_below_tan5():
    """mu = 0.08 < tan 5 deg: the block slides down with
    a = g (sin th - mu cos th) = 0.0732 m/s^2, i.e. 36.6 mm in 1 s."""
    th = math.radians(5)
    a = G * (math.sin(th) - 0.08 * math.cos(th))
    d_half, d_end = _slide(0.08)
    assert d_end > 2 * d_half > 0  # accelerating
    # SAP's O(dt) "gliding" error: measured 36.63 vs 36.59 mm.
    assert d_end == pytest.approx(0.5 * a * 1.0 ** 2, rel=0.01)


def test_deck_block_sticks_above_tan5():
    """mu = 0.095 > tan 5 deg: the block stays put.  SAP's friction
    regularisation lets a "stuck" contact creep at a constant rate of order
    sigma g sin(th) dt (sigma = 1e-3, about 1 um/s); measured 0.43 um/s,
    the same for any mu from 0.088 to 0.095.  Bound: 2 um in 1 s (4.6x the
    measured creep, 18000x below the 36.6 mm slid at mu = 0.08)."""
    d_half, d_end = _slide(0.095)
    assert abs(d_end) < 2e-6
    assert abs(d_half) < 1e-6


# --------------------------------------------------------------------------
# Cinder blocks and steps.
# --------------------------------------------------------------------------

def _drop_balls(config, xys, r=0.05, t=0.5):
    def add(plant):
        return [add_ball(plant, f"ball_{i}", r) for i in range(len(xys))]

    rig = Rig(config, add)
    for body, (x, y) in zip(rig.bodies, xys):
        rig.place(body, RigidTransform([x, y, rig.info.height_at(x, y)
                                        + r + 0.02]))
    rig.advance(t)
    return [rig.pose(b).translation()[2] for b in rig.bodies], rig


def test_cinder_block_tops_at_configured_heights():
    """A ball dropped on each block rests at h + r within 1 mm; one dropped
    beside the blocks rests on the ground at r (the blocks are finite)."""
    cfg = mut.CinderBlocks(blocks=[
        mut.Block(center_xy=[0.5, 0.1], height=0.075),
        mut.Block(center_xy=[0.9, -0.1], height=0.15, yaw_deg=30.0),
        mut.Block(center_xy=[1.5, 0.0], size_xy=[0.2, 0.6], height=0.3)])
    xys = [(0.5, 0.1), (0.9, -0.1), (1.5, 0.25), (0.5, 0.5)]
    expected = [0.075, 0.15, 0.3, 0.0]
    zs, rig = _drop_balls(cfg, xys)
    for z, h, xy in zip(zs, expected, xys):
        assert z == pytest.approx(h + 0.05, abs=1e-3), xy
        assert rig.info.height_at(*xy) == pytest.approx(h)


def test_steps_tops_at_configured_heights():
    """Each tread holds a ball at heights[i] + r within 1 mm."""
    cfg = mut.Steps(start_x=0.5, tread_depth=0.3, heights=[0.05, 0.12, 0.06])
    xys = [(0.65, 0.0), (0.95, 0.3), (1.25, -0.3), (0.3, 0.0)]
    expected = [0.05, 0.12, 0.06, 0.0]
    zs, rig = _drop_balls(cfg, xys)
    for z, h, xy in zip(zs, expected, xys):
        assert z == pytest.approx(h + 0.05, abs=1e-3), xy


# --------------------------------------------------------------------------
# Balance board.
# --------------------------------------------------------------------------

def _board_angle(rig):
    joint = rig.plant.GetJointByName(rig.info.balance_board_joint)
    return joint.get_angle(rig.plant_context)


def test_balance_board_pivots_under_offset_load():
    """A 20 kg foot on the +x end tips the board (+x end down) to its
    12 deg stop; the symmetric standing proxy keeps it level."""
    cfg = mut.BalanceBoard()
    top = cfg.top_height

    rig = Rig(cfg, lambda p: add_foot_proxy(p, 20.0))
    rig.place(rig.bodies, RigidTransform([0.17, 0, top]))
    rig.advance(0.6)
    angle = _board_angle(rig)
    assert angle > math.radians(10.0)
    assert angle <= math.radians(cfg.max_tilt_deg) + 1e-3

    rig = Rig(cfg, add_standing_proxy)
    rig.place(rig.bodies, RigidTransform([0, 0, top]))
    rig.advance(0.6)
    assert abs(_board_angle(rig)) < math.radians(0.1)
    assert rig.contact_force_on(rig.bodies)[2] == pytest.approx(
        ROBOT_MASS * G, rel=0.01)


def test_balance_board_hinge_spring_static_angle():
    """With a hinge spring K, a 10 kg foot at lever d settles where
    K th = m g (d cos th + h sin th) + m_b g z_b sin th (torque balance
    about the hinge; h, z_b: heights of the foot's and board's CoM above
    the hinge when level; both destabilise as the board tips)."""
    K, m, d = 400.0, 10.0, 0.15
    cfg = mut.BalanceBoard(hinge_stiffness=K, hinge_damping=5.0)
    rig = Rig(cfg, lambda p: add_foot_proxy(p, m))
    rig.place(rig.bodies, RigidTransform([d, 0, cfg.top_height]))
    rig.advance(1.5)
    th = _board_angle(rig)
    h = cfg.top_height - cfg.hinge_height + 0.04
    z_b = cfg.top_height - 0.5 * cfg.thickness - cfg.hinge_height
    from scipy.optimize import brentq
    th_ref = brentq(lambda x: K * x - m * G * (d * math.cos(x)
                                               + h * math.sin(x))
                    - cfg.mass * G * z_b * math.sin(x), 0, 0.5)
    assert th == pytest.approx(th_ref, rel=0.01)
    assert np.allclose(rig.info.hinge_axis_W, [0, 1, 0])


# --------------------------------------------------------------------------
# Gravel.
# --------------------------------------------------------------------------

def _gravel_poses(seed, cfg):
    rig_plant = Rig(cfg, lambda p: None, seed=seed)
    inspector = rig_plant.scene_graph.model_inspector()
    poses = {}
    for gid in inspector.GetAllGeometryIds():
        name = inspector.GetName(gid)
        if "gravel_" in name and "visual" not in name:
            poses[name] = RigidTransform(inspector.GetPoseInFrame(gid))
    return poses


def test_gravel_is_seeded_and_tilt_bounded():
    """Same seed -> same layout; different seed -> different; every stone
    (read back from SceneGraph) tilts <= max_tilt_deg, and the bound is
    actually used (some stone tilts > 90% of it)."""
    cfg = mut.Gravel(num_pieces=300, max_tilt_deg=15.0)
    a, b, c = (_gravel_poses(s, cfg) for s in (7, 7, 8))
    assert len(a) == 300
    assert all(a[n].IsExactlyEqualTo(b[n]) for n in a)
    assert not all(a[n].IsNearlyEqualTo(c[n], 1e-6) for n in a)
    tilts = np.array([math.acos(min(1.0, X.rotation().matrix()[2, 2]))
                      for X in a.values()])
    assert tilts.max() <= math.radians(15.0) + 1e-12
    assert tilts.max() > 0.9 * math.radians(15.0)
    xy = np.array([X.translation()[:2] for X in a.values()])
    assert np.all(np.abs(xy - cfg.center_xy) <= 0.5 * np.array(cfg.size_xy))


def test_foot_rests_on_gravel():
    """A dropped 30 kg foot comes to rest on the stones (not through
    them): velocity ~ 0, contact force = m g within 1%, touching stones."""
    cfg = mut.Gravel()
    rig = Rig(cfg, lambda p: add_foot_proxy(p, 30.0), seed=3)
    top = max(p.X_WP.translation()[2] + 0.5 * np.linalg.norm(p.size)
              for p in rig.info.gravel_pieces)
    rig.place(rig.bodies, RigidTransform([0.0, 0.0, top + 0.01]))
    rig.advance(1.0)
    v = rig.plant.EvalBodySpatialVelocityInWorld(rig.plant_context,
                                                 rig.bodies)
    assert np.linalg.norm(v.translational()) < 1e-3
    assert rig.contact_force_on(rig.bodies)[2] == pytest.approx(
        30.0 * G, rel=0.01)
    names = rig.contact_geometry_names(rig.bodies)
    assert any(n.startswith("terrain_gravel_") for n in names), names
    assert rig.pose(rig.bodies).translation()[2] > -1e-3


# --------------------------------------------------------------------------
# Configs: YAML and validation.
# --------------------------------------------------------------------------

@dataclasses.dataclass
class _Scenario:
    terrain: mut.TerrainConfig = dataclasses.field(default_factory=mut.Cement)


def test_yaml_tagged_union():
    """Every kind loads by tag with defaults for unset fields, and
    validates; nested blocks load too."""
    for kind in mut.TERRAIN_KINDS:
        s = yaml_load_typed(schema=_Scenario,
                            data=f"terrain: !{kind.__name__} {{}}")
        assert s.terrain == kind()
        mut.validate_terrain(s.terrain)
    s = yaml_load_typed(schema=_Scenario, data="""
terrain: !CinderBlocks
  blocks:
    - {center_xy: [1.0, 0.0], height: 0.15}
""")
    assert s.terrain.blocks == [mut.Block(center_xy=[1.0, 0.0], height=0.15)]
    s = yaml_load_typed(schema=_Scenario,
                        data="terrain: !Grass {point_stiffness: 2.0e+4}")
    assert s.terrain == mut.Grass(point_stiffness=2e4)


@pytest.mark.parametrize("config, field", [
    (mut.Cement(friction=-0.1), "Cement.friction"),
    (mut.Grass(point_stiffness=0.0), "Grass.point_stiffness"),
    (mut.Grass(relaxation_time=-1.0), "Grass.relaxation_time"),
    (mut.Cement(hunt_crossley_dissipation=float("nan")),
     "Cement.hunt_crossley_dissipation"),
    (mut.Gravel(max_tilt_deg=-5.0), "Gravel.max_tilt_deg"),
    (mut.Gravel(piece_size_min=0.06), "Gravel.piece_size_max"),
    (mut.Gravel(size_xy=[1.0]), "Gravel.size_xy"),
    (mut.Gravel(num_pieces=-1), "Gravel.num_pieces"),
    (mut.CinderBlocks(blocks=[mut.Block(), mut.Block(height=-0.1)]),
     r"CinderBlocks.blocks\[1\].height"),
    (mut.CinderBlocks(blocks=[mut.Block(size_xy=[0.4, 0.0])]),
     r"CinderBlocks.blocks\[0\].size_xy"),
    (mut.Steps(heights=[0.1, 0.0]), r"Steps.heights\[1\]"),
    (mut.Steps(tread_depth=0.0), "Steps.tread_depth"),
    (mut.BalanceBoard(hinge_height=0.2), "BalanceBoard.hinge_height"),
    (mut.BalanceBoard(max_tilt_deg=30.0), "BalanceBoard.max_tilt_deg"),
    (mut.BalanceBoard(mass=0.0), "BalanceBoard.mass"),
    (mut.Slope(angle_deg=60.0), "Slope.angle_deg"),
    (mut.Slope(friction=-0.3), "Slope.friction"),
])
def test_bad_config_names_field(config, field):
    with pytest.raises(ThorInputError, match=field):
        mut.validate_terrain(config)
    # add_terrain validates too, before touching the plant.
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3),
                                  builder)
    with pytest.raises(ThorInputError, match=field):
        mut.add_terrain(plant, sg, config)


def test_defaults_are_valid():
    for kind in mut.TERRAIN_KINDS:
        mut.validate_terrain(kind())
    with pytest.raises(ThorInputError, match="terrain must be one of"):
        mut.validate_terrain("grass")
