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
                 approximation="sap", contact_model="point", footholds=None):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=1e-3, contact_model=contact_model,
                                 discrete_contact_approximation=approximation,
                                 use_sampled_output_ports=False),
            builder)
        self.info = mut.add_terrain(self.plant, self.scene_graph, config,
                                    random_seed=seed, foot=foot,
                                    contact_model=contact_model,
                                    footholds=footholds)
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


def _terrain_shapes(rig):
    """The shapes of the terrain's proximity geometries."""
    inspector = rig.scene_graph.model_inspector()
    from pydrake.geometry import Role

    return [inspector.GetShape(g) for g in inspector.GetAllGeometryIds(
        Role.kProximity) if inspector.GetName(g).split("::")[-1]
        .startswith(mut.GEOMETRY_PREFIX)]


def test_ground_beside_fixed_geometry_is_a_box_not_a_halfspace():
    """A HalfSpace in a broadphase tree with other geometry crashes Drake
    1.51.1 at random (its infinite bounding box; see
    ``_Builder.ground``), so beside fixed stones the ground is the 20 m
    box: no HalfSpace among the terrain's geometries, a ball dropped 3 m
    out rests on the box at r and one on the bed rests on a stone, above
    r.  Plain cement keeps its single HalfSpace."""
    from pydrake.geometry import Box, HalfSpace

    cfg = mut.Gravel(center_xy=[0.0, 0.0], size_xy=[1.0, 1.0],
                     num_pieces=300)
    zs, rig = _drop_balls(cfg, [(3.0, 0.0), (0.0, 0.0)])
    assert zs[0] == pytest.approx(0.05, abs=1e-3)
    assert zs[1] > 0.05 + 2e-3
    shapes = _terrain_shapes(rig)
    assert len(shapes) > 300 - 50      # the kept stones and the ground
    assert not any(isinstance(x, HalfSpace) for x in shapes)
    assert all(isinstance(x, Box) for x in shapes)
    _, plain = _drop_balls(mut.Cement(), [(0.0, 0.0)])
    (only,) = _terrain_shapes(plain)
    assert isinstance(only, HalfSpace)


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


# --------------------------------------------------------------------------
# Hydroelastic contact: soles are compliant pads.
# --------------------------------------------------------------------------

HYDRO = "hydroelastic_with_fallback"
SOLE_PAD = mut.SoleContact()
SOLE_AREA = SOLE[0] * SOLE[1]


def add_pad_foot(plant, mass, name="pad_foot", com_x=0.0, com_z=0.04):
    """A 0.25 x 0.14 m foot with the compliant sole pad of the robot
    (``make_sole_properties``); origin at the sole bottom centre."""
    from pydrake.geometry import Box

    G = UnitInertia.SolidBox(*SOLE, 0.08).ShiftFromCenterOfMass(
        [-com_x, 0, -com_z])
    body = plant.AddRigidBody(name, plant.AddModelInstance(name),
                              SpatialInertia(mass, [com_x, 0, com_z], G))
    h = SOLE_PAD.thickness
    plant.RegisterCollisionGeometry(
        body, RigidTransform([0, 0, 0.5 * h]), Box(*SOLE, h),
        f"{name}_pad", mut.make_sole_properties(SOLE_PAD, FOOT))
    return body


def hydro_wrench(rig, body, point_W):
    """Hydroelastic force [N] and moment about ``point_W`` [N m] on
    ``body``, world frame, and the number of point contacts on it."""
    results = rig.plant.get_contact_results_output_port().Eval(
        rig.plant_context)
    inspector = rig.scene_graph.model_inspector()
    f, m = np.zeros(3), np.zeros(3)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        body_M = rig.plant.GetBodyFromFrameId(
            inspector.GetFrameId(surface.id_M()))
        body_N = rig.plant.GetBodyFromFrameId(
            inspector.GetFrameId(surface.id_N()))
        F = info.F_Ac_W()  # on the body of geometry M, at the centroid
        if body_M.index() == body.index():
            sign = 1.0
        elif body_N.index() == body.index():
            sign = -1.0
        else:
            continue
        fc = sign * F.translational()
        f += fc
        m += sign * F.rotational() + np.cross(
            surface.centroid() - point_W, fc)
    n_point = sum(
        1 for i in range(results.num_point_pair_contacts())
        if body.index() in (results.point_pair_contact_info(i).bodyA_index(),
                            results.point_pair_contact_info(i).bodyB_index()))
    return f, m, n_point


def grass_layer_stiffness(cfg=mut.Grass(), pad=SOLE_PAD):
    """Stiffness per area [Pa/m] of the grass layer in series with the
    sole pad: 1 / (t / E + (h / 2) / E_pad)."""
    return 1.0 / (cfg.layer_thickness / cfg.hydroelastic_modulus
                  + 0.5 * pad.thickness / pad.hydroelastic_modulus)


@pytest.mark.parametrize("approximation", ["sap", "lagged"])
def test_hydroelastic_grass_sinkage(approximation):
    """One pad-soled foot carrying half of THOR (THOR's double-support
    pressure, 8.4 kPa) dropped on the grass layer sinks 1-2 cm, within 10%
    of p / k (k: layer and pad in series), touching the layer with a
    pressure patch (no point contact), and carries m g."""
    m = 0.5 * ROBOT_MASS
    rig = Rig(mut.Grass(), lambda p: add_pad_foot(p, m), contact_model=HYDRO,
              approximation=approximation)
    rig.place(rig.bodies, RigidTransform([0, 0, 0.0]))
    rig.advance(1.0)
    X = rig.pose(rig.bodies)
    sink = -X.translation()[2]
    expected = m * G / (SOLE_AREA * grass_layer_stiffness())
    assert 0.010 <= sink <= 0.020
    assert sink == pytest.approx(expected, rel=0.1)
    f, _, n_point = hydro_wrench(rig, rig.bodies, X.translation())
    assert n_point == 0
    assert f[2] == pytest.approx(m * G, rel=0.01)


def test_hydroelastic_grass_tilt_stiffness_is_winkler():
    """A foot whose CoM is 2 cm towards its toe tilts into the grass; the
    contact moment about the sole centre over the tilt is the Winkler
    tilt stiffness K = k b L^3 / 12 of the layer (k: layer and pad in
    series) within 30%, and balances the load's moment."""
    m, e, hc = 30.0, 0.02, 0.04
    rig = Rig(mut.Grass(), lambda p: add_pad_foot(p, m, com_x=e, com_z=hc),
              contact_model=HYDRO)
    rig.place(rig.bodies, RigidTransform([0, 0, 0.0]))
    rig.advance(1.5)
    X = rig.pose(rig.bodies)
    from pydrake.math import RollPitchYaw
    pitch = RollPitchYaw(X.rotation()).pitch_angle()
    _, moment, _ = hydro_wrench(rig, rig.bodies, X.translation())
    assert pitch > 0.02  # toe down, by degrees
    # Edge still loaded: the heel has not lifted out of the layer.
    assert 0.5 * SOLE[0] * pitch < -X.translation()[2]
    k_winkler = grass_layer_stiffness() * SOLE[1] * SOLE[0] ** 3 / 12
    assert abs(moment[1]) / pitch == pytest.approx(k_winkler, rel=0.3)
    load = m * G * (e * math.cos(pitch) + hc * math.sin(pitch))
    assert abs(moment[1]) == pytest.approx(load, rel=0.02)


def test_grass_ground_geometry_per_contact_model():
    """Point contact: the grass is today's HalfSpace with no hydroelastic
    properties (the layer fields change nothing: the standing proxy sinks
    m g / (8 k)).  Hydroelastic: a compliant tetrahedral slab 2 t thick,
    top at z = 0, with modulus E and a vertex layer at z = -t."""
    from pydrake.geometry import HalfSpace, Mesh

    def ground(contact_model, cfg):
        rig = Rig(cfg, lambda p: None, contact_model=contact_model)
        inspector = rig.scene_graph.model_inspector()
        (gid,) = [g for g in inspector.GetAllGeometryIds()
                  if inspector.GetName(g) == "terrain_ground"]
        return (inspector.GetShape(gid), inspector.GetPoseInFrame(gid),
                inspector.GetProximityProperties(gid))

    cfg = mut.Grass(hydroelastic_modulus=1.0, layer_thickness=0.4)
    shape, _, props = ground("point", cfg)
    assert isinstance(shape, HalfSpace)
    assert not props.HasGroup("hydroelastic")
    sink, _, _ = stand(cfg)
    assert sink == pytest.approx(
        ROBOT_MASS * G / (8 * mut.Grass().point_stiffness), rel=0.02)
    cfg = mut.Grass(layer_thickness=0.12)
    shape, X, props = ground(HYDRO, cfg)
    assert isinstance(shape, Mesh)
    assert X.IsExactlyEqualTo(RigidTransform())
    assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == \
        cfg.hydroelastic_modulus
    text = shape.source().in_memory().mesh_file.contents().decode()
    n = int(text.split("POINTS ")[1].split()[0])
    rows = text.split("double\n")[1].split("\n")[:n]
    pts = np.array([[float(v) for v in r.split()] for r in rows])
    assert sorted(set(pts[:, 2])) == pytest.approx([-0.24, -0.12, 0.0])
    assert pts[:, :2].min() == -10.0 and pts[:, :2].max() == 10.0


# --------------------------------------------------------------------------
# Loose stones.
# --------------------------------------------------------------------------

PATH = [[0.0, 0.1], [0.2, -0.1], [0.4, 0.1]]


def _stone_rig(seed=0, contact_model=HYDRO, add=lambda p: None, **kw):
    cfg = mut.Cement(features=[mut.LooseStones(footholds_xy=PATH, **kw)])
    return Rig(cfg, add, seed=seed, contact_model=contact_model)


def test_loose_stones_are_seeded_bodies_under_the_footholds():
    """Same seed -> same stones; another seed -> others.  Each stone is a
    free body ``terrain_stone_NN`` of the terrain instance, lying flat on
    the ground (smallest edge vertical), 2-5 cm, within ``spread`` of its
    foothold."""
    a, b, c = (_stone_rig(seed=s) for s in (4, 4, 5))
    pa, pb, pc = (r.info.free_pieces for r in (a, b, c))
    assert len(pa) == 3 * len(PATH)
    assert all(p.X_WP.IsExactlyEqualTo(q.X_WP) for p, q in zip(pa, pb))
    assert not all(p.X_WP.IsNearlyEqualTo(q.X_WP, 1e-6)
                   for p, q in zip(pa, pc))
    instance = a.plant.GetModelInstanceByName(mut.TERRAIN_MODEL_INSTANCE)
    for k, p in enumerate(pa):
        assert p.name == f"terrain_stone_{k:02d}"
        body = a.plant.GetBodyByName(p.name, instance)
        X = a.pose(body)
        assert X.IsNearlyEqualTo(p.X_WP, 1e-12)
        assert np.all((0.02 <= p.size) & (p.size <= 0.05))
        assert p.size[2] == p.size.min()
        assert X.translation()[2] == pytest.approx(0.5 * p.size[2])
        foothold = np.array(PATH[k // 3])
        assert np.linalg.norm(X.translation()[:2] - foothold) <= 0.06 + 1e-12
    xy = np.array([p.X_WP.translation()[:2] for p in pa])
    r = np.array([0.5 * np.hypot(*p.size[:2]) for p in pa])
    for i in range(len(pa)):
        for j in range(i):
            assert np.linalg.norm(xy[i] - xy[j]) > r[i] + r[j]


@pytest.mark.parametrize("contact_model", ["point", HYDRO])
def test_loose_stones_are_at_rest(contact_model):
    """Left alone for 0.5 s, every stone is still (|v| < 1 mm/s) and where
    it was laid (within 0.5 mm)."""
    rig = _stone_rig(seed=2, contact_model=contact_model)
    rig.advance(0.5)
    instance = rig.plant.GetModelInstanceByName(mut.TERRAIN_MODEL_INSTANCE)
    for p in rig.info.free_pieces:
        body = rig.plant.GetBodyByName(p.name, instance)
        v = rig.plant.EvalBodySpatialVelocityInWorld(rig.plant_context, body)
        assert np.linalg.norm(v.translational()) < 1e-3, p.name
        d = rig.pose(body).translation() - p.X_WP.translation()
        assert np.linalg.norm(d) < 5e-4, p.name


@pytest.mark.parametrize("contact_model", ["point", HYDRO])
def test_loaded_sole_moves_a_loose_stone(contact_model):
    """A 30.6 kg (300 N) foot dropped with a stone under its heel half
    shifts the stone by >= 5 mm or tips it by >= 5 deg.  With point
    contact the sole touches through its corner spheres, so a heel corner
    sphere lands on the stone's top edge."""
    add = {"point": lambda p: add_foot_proxy(p, 300.0 / G),
           HYDRO: lambda p: add_pad_foot(p, 300.0 / G)}[contact_model]
    cfg = mut.Cement(features=[mut.LooseStones(
        footholds_xy=[[0.0, 0.0]], per_foothold=1, spread=0.0)])
    rig = Rig(cfg, add, contact_model=contact_model)
    stone = rig.info.free_pieces[0]
    top = stone.size[2]
    if contact_model == "point":
        # Heel-right sphere centre just outside the stone's +x top edge.
        edge = stone.X_WP.rotation().col(0) * (0.5 * stone.size[0] + 0.004)
        xy = edge[:2] + [0.125, 0.07]
    else:
        xy = (0.07, 0.0)
    rig.place(rig.bodies, RigidTransform([xy[0], xy[1], top + 0.005]))
    rig.advance(0.6)
    body = rig.plant.GetBodyByName(stone.name)
    X = rig.pose(body)
    shift = np.linalg.norm(X.translation() - stone.X_WP.translation())
    R = X.rotation().matrix() @ stone.X_WP.rotation().matrix().T
    angle = math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    assert shift >= 5e-3 or angle >= 5.0, (shift, angle)


def test_loose_stones_take_footholds_from_add_terrain():
    """With no ``footholds_xy`` the stones go under the ``footholds`` given
    to add_terrain; with neither, the error names the field."""
    cfg = mut.Cement(features=[mut.LooseStones(per_foothold=2)])
    rig = Rig(cfg, lambda p: None, footholds=[(1.0, 2.0)])
    assert len(rig.info.free_pieces) == 2
    for p in rig.info.free_pieces:
        assert np.linalg.norm(p.X_WP.translation()[:2] - [1.0, 2.0]) <= 0.06
    with pytest.raises(ThorInputError,
                       match=r"Cement.features\[0\].footholds_xy is empty"):
        Rig(cfg, lambda p: None)
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3),
                                  builder)
    with pytest.raises(ThorInputError,
                       match=r"^terrain.features\[0\].footholds_xy is empty"):
        mut.add_terrain(plant, sg, cfg, prefix="terrain")


# --------------------------------------------------------------------------
# Features: plates, pits, debris.
# --------------------------------------------------------------------------

def _feet_on(cfg, xys, contact_model, t=0.5):
    def add(plant):
        if contact_model == "point":
            return [add_foot_proxy(plant, 30.0, f"foot_{i}")
                    for i in range(len(xys))]
        return [add_pad_foot(plant, 30.0, f"foot_{i}")
                for i in range(len(xys))]

    rig = Rig(cfg, add, contact_model=contact_model)
    for body, (x, y) in zip(rig.bodies, xys):
        rig.place(body, RigidTransform([x, y, rig.info.height_at(x, y)
                                        + 0.005]))
    rig.advance(t)
    return [rig.pose(b).translation()[2] for b in rig.bodies], rig


@pytest.mark.parametrize("contact_model", ["point", HYDRO])
def test_sole_rests_on_plate_top_and_pit_floor(contact_model):
    """30 kg feet rest on a 3 cm plate's top, a 3 cm pit's floor and the
    ground beside them, within 1 mm, with either contact model; height_at
    reports the same surfaces."""
    cfg = mut.Cement(features=[mut.Plate(center_xy=[0.5, 0.0]),
                               mut.Pit(center_xy=[-0.5, 0.2])])
    xys = [(0.5, 0.0), (-0.5, 0.2), (0.0, -0.6)]
    expected = [0.03, -0.03, 0.0]
    zs, rig = _feet_on(cfg, xys, contact_model)
    for z, h, xy in zip(zs, expected, xys):
        assert rig.info.height_at(*xy) == pytest.approx(h)
        assert z == pytest.approx(h, abs=1e-3), xy


def test_features_compose_with_grounds():
    """Balls rest in a pit between steps, on a plate beside cinder blocks
    and in a pit in gravel (point contact), each at height_at + r within
    1 mm; a foot rests on a yawed plate on the slope deck and on a plate
    on hydroelastic grass, at height_at within 1 mm."""
    r = 0.05
    cfg = mut.Slope(friction=1.0, features=[mut.Plate(center_xy=[0.3, 0.0],
                                                      yaw_deg=30.0)])
    h = 0.03 / math.cos(math.radians(5)) + math.tan(math.radians(5)) * 0.3
    rig = Rig(cfg, lambda p: add_foot_proxy(p, 10.0))
    assert rig.info.height_at(0.3, 0.0) == pytest.approx(h, abs=1e-9)
    R_WD = mut.slope_rotation(cfg)
    rig.place(rig.bodies, RigidTransform(R_WD, [0.3, 0.0, h + 0.002]))
    rig.advance(0.5)
    p = rig.pose(rig.bodies).translation()
    assert np.linalg.norm(p[:2] - [0.3, 0.0]) < 1e-3
    assert p[2] == pytest.approx(h, abs=1e-3)
    cases = [
        (mut.Steps(features=[mut.Pit(center_xy=[0.0, 0.0], depth=0.05)]),
         (0.0, 0.0), "point", -0.05),
        (mut.CinderBlocks(features=[mut.Plate(center_xy=[0.0, 0.5],
                                              height=0.02)]),
         (0.0, 0.5), "point", 0.02),
        (mut.Gravel(num_pieces=50, features=[mut.Pit(center_xy=[0, 0])]),
         (0.0, 0.0), "point", -0.03),
    ]
    for cfg, xy, cm, h in cases:
        def add(plant):
            return add_ball(plant, "ball", r)
        rig = Rig(cfg, add, contact_model=cm)
        assert rig.info.height_at(*xy) == pytest.approx(h, abs=1e-9), cfg
        rig.place(rig.bodies, RigidTransform([xy[0], xy[1], h + r + 0.01]))
        rig.advance(0.5)
        p = rig.pose(rig.bodies).translation()
        assert np.linalg.norm(p[:2] - xy) < 0.01, cfg
        assert p[2] == pytest.approx(h + r, abs=1e-3), cfg
    zs, _ = _feet_on(mut.Grass(features=[mut.Plate(center_xy=[0.5, 0])]),
                     [(0.5, 0.0)], HYDRO)
    assert zs[0] == pytest.approx(0.03, abs=1e-3)


def test_overlapping_pits_floor_is_the_shallower():
    """Two overlapping pits: where both are, the ball rests on the
    shallower floor; elsewhere on each one's own floor."""
    cfg = mut.Cement(features=[
        mut.Pit(center_xy=[0.0, 0.0], size_xy=[0.4, 0.4], depth=0.03),
        mut.Pit(center_xy=[0.3, 0.0], size_xy=[0.4, 0.4], depth=0.06)])
    xys = [(-0.12, 0.0), (0.15, 0.0), (0.42, 0.0)]
    zs, rig = _drop_balls(cfg, xys, r=0.03)
    for z, h, xy in zip(zs, [-0.03, -0.03, -0.06], xys):
        assert rig.info.height_at(*xy) == pytest.approx(h)
        assert z == pytest.approx(h + 0.03, abs=1e-3), xy


def test_fixed_gravel_stones_clear_features():
    """Fixed Gravel stones are left out of a plate, a pit and the discs of
    loose stones; the rest of the layout is the plain one."""
    plain = mut.Gravel(num_pieces=400)
    cfg = mut.Gravel(num_pieces=400, features=[
        mut.Plate(center_xy=[0.5, 0.0]), mut.Pit(center_xy=[-0.5, 0.0]),
        mut.LooseStones(footholds_xy=[[0.0, 0.3]])])
    a = Rig(plain, lambda p: None, seed=3).info.gravel_pieces
    b = Rig(cfg, lambda p: None, seed=3)
    kept = b.info.gravel_pieces
    assert 300 < len(kept) < len(a)
    names = {p.name: p for p in a}
    for p in kept:
        assert p.X_WP.IsExactlyEqualTo(names[p.name].X_WP)
        x, y = p.X_WP.translation()[:2]
        for cx in (0.5, -0.5):
            assert not (abs(x - cx) < 0.2 and abs(y) < 0.15), p.name
        for q in b.info.free_pieces:
            d = np.linalg.norm(q.X_WP.translation()[:2] - [x, y])
            assert d > 0.5 * np.linalg.norm(q.size[:2]), p.name


def test_pit_is_refused_where_impossible():
    for cfg in (mut.Slope(features=[mut.Pit()]),
                mut.BalanceBoard(features=[mut.Pit()])):
        with pytest.raises(ThorInputError,
                           match=r"terrain.features\[0\]: a Pit is not "
                                 "possible on"):
            mut.validate_terrain(cfg, prefix="terrain")
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3),
                                  builder)
    with pytest.raises(ThorInputError, match=r"features\[1\]: a Pit is not "
                       "possible on Grass with hydroelastic"):
        mut.add_terrain(plant, sg, mut.Grass(
            features=[mut.Plate(), mut.Pit()]), contact_model=HYDRO)


@pytest.mark.parametrize("free", [False, True])
def test_debris_is_seeded_flat_and_off_height_at(free):
    """Debris boards lie flat in their region at seeded spots (same seed,
    same spots), on the plate they fall on, not overlapping, and are left
    out of height_at; free ones are bodies of the terrain instance that
    stay at rest."""
    feats = [mut.Plate(center_xy=[0.5, 0.0], size_xy=[1.0, 1.0]),
             mut.Debris(center_xy=[0.5, 0.0], size_xy=[0.6, 0.6], count=4,
                        free=free)]
    cfg = mut.Cement(features=feats)
    a = Rig(cfg, lambda p: None, seed=1, contact_model=HYDRO)
    b = Rig(cfg, lambda p: None, seed=1, contact_model=HYDRO)
    pieces = a.info.free_pieces if free else a.info.fixed_debris
    other = b.info.free_pieces if free else b.info.fixed_debris
    assert len(pieces) == 4
    assert all(p.X_WP.IsExactlyEqualTo(q.X_WP) for p, q in zip(pieces, other))
    for p in pieces:
        x, y, z = p.X_WP.translation()
        assert abs(x - 0.5) <= 0.3 and abs(y) <= 0.3
        assert z == pytest.approx(0.03 + 0.01)  # on the plate, 2 cm board
        assert a.info.height_at(x, y) == pytest.approx(0.03)
        assert p.X_WP.rotation().matrix()[2, 2] == pytest.approx(1.0)
    if free:
        a.advance(0.3)
        for p in pieces:
            body = a.plant.GetBodyByName(p.name)
            assert a.pose(body).translation() == pytest.approx(
                p.X_WP.translation(), abs=5e-4)


@dataclasses.dataclass
class _FeatureScenario:
    terrain: mut.TerrainConfig = dataclasses.field(default_factory=mut.Cement)


def test_feature_yaml_round_trip():
    """Every feature tag loads, with defaults for unset fields, on any
    terrain, and survives a dump and reload."""
    from pydrake.common.yaml import yaml_dump_typed

    text = """
terrain: !Gravel
  num_pieces: 10
  features:
    - !Plate {center_xy: [0.3, 0.1], yaw_deg: 15}
    - !Pit {center_xy: [-0.3, 0.1], depth: 0.05}
    - !Debris {count: 2, shape: stone, free: true}
    - !LooseStones {footholds_xy: [[0.0, 0.1], [0.2, -0.1]]}
"""
    s = yaml_load_typed(schema=_FeatureScenario, data=text)
    assert s.terrain.features == [
        mut.Plate(center_xy=[0.3, 0.1], yaw_deg=15.0),
        mut.Pit(center_xy=[-0.3, 0.1], depth=0.05),
        mut.Debris(count=2, shape="stone", free=True),
        mut.LooseStones(footholds_xy=[[0.0, 0.1], [0.2, -0.1]])]
    again = yaml_load_typed(schema=_FeatureScenario,
                            data=yaml_dump_typed(s))
    assert again == s
    for kind in mut.TERRAIN_KINDS:
        s = yaml_load_typed(schema=_FeatureScenario, data=(
            f"terrain: !{kind.__name__} {{features: [!Plate {{}}]}}"))
        assert s.terrain == kind(features=[mut.Plate()])


def test_scenario_loads_plate_and_pit_on_cement():
    """The touchdown-test terrains load through the scenario loader."""
    from thor_drake.scenario import load_scenario

    for tag, cls in (("Plate", mut.Plate), ("Pit", mut.Pit)):
        s = load_scenario(text=(
            f"terrain: !Cement {{features: [!{tag} "
            "{center_xy: [0.35, -0.1]}]}\n"))
        assert s.terrain == mut.Cement(features=[cls(center_xy=[0.35, -0.1])])
    with pytest.raises(ThorInputError,
                       match=r"terrain.features\[0\].depth must be > 0, "
                             r"got -0.01"):
        load_scenario(text="terrain: !Cement {features: [!Pit "
                           "{depth: -0.01}]}\n")


@pytest.mark.parametrize("feature, field", [
    (mut.Plate(height=0.0), r"features\[1\].height must be > 0"),
    (mut.Plate(size_xy=[0.4]), r"features\[1\].size_xy must be a list"),
    (mut.Pit(depth=-0.01), r"features\[1\].depth must be > 0, got -0.01"),
    (mut.Pit(depth=0.6), r"features\[1\].depth must be <= 0.5"),
    (mut.Pit(center_xy=[9.9, 0.0]), r"features\[1\].center_xy must keep"),
    (mut.Debris(count=0), r"features\[1\].count must be an int >= 1"),
    (mut.Debris(shape="brick"), r"features\[1\].shape must be one of"),
    (mut.Debris(board_size=[0.2, 0.0, 0.02]),
     r"features\[1\].board_size must be > 0"),
    (mut.LooseStones(per_foothold=0), r"features\[1\].per_foothold"),
    (mut.LooseStones(footholds_xy=[[0.0, 0.0]] * 14),
     r"features\[1\].per_foothold times the footholds must be <= 40"),
    (mut.LooseStones(size_min=0.06), r"features\[1\].size_max must be >="),
    (mut.LooseStones(footholds_xy=[[0.0]]),
     r"features\[1\].footholds_xy\[0\] must be a list of 2"),
    (mut.LooseStones(hydroelastic_modulus=0.0),
     r"features\[1\].hydroelastic_modulus must be > 0"),
])
def test_bad_feature_names_field(feature, field):
    cfg = mut.Cement(features=[mut.Plate(), feature])
    with pytest.raises(ThorInputError, match="terrain." + field):
        mut.validate_terrain(cfg, prefix="terrain")


def test_bad_grass_layer_names_field():
    with pytest.raises(ThorInputError,
                       match="terrain.hydroelastic_modulus must be > 0"):
        mut.validate_terrain(mut.Grass(hydroelastic_modulus=0.0), "terrain")
    with pytest.raises(ThorInputError,
                       match="terrain.layer_thickness must be <= 0.5"):
        mut.validate_terrain(mut.Grass(layer_thickness=0.8), "terrain")
