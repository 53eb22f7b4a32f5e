"""Terrain probe: one THOR sole under a vertical load, dropped on a terrain.

:func:`probe_sole` builds a small plant with the scenario's terrain (the
same :func:`~thor_drake.world.terrain.add_terrain` call and seed as the
station) and one sole with the station's contact geometry and settings
(``plant.contact_model``, ``discrete_contact_approximation``,
``time_step``, the ``plant.sole`` pad), drops it and reports how it
settles: tilt, penetration, sinkage, the normal force and the centre of
pressure (CoP) two ways, from the contact results and from a simulated
F/T wrench.

The probe is two bodies:

- the **sole**, a copy of THOR's ``l_sole`` body (0.7 kg, its inertia and
  its collision geometry read from the station's model after
  :func:`thor_drake.model.set_sole_contact`): four radius-0.01 m corner
  spheres with ``"point"``, the compliant-hydroelastic pad with
  ``"hydroelastic_with_fallback"``.  Its origin is the F/T sensor, the sole
  bottom is :data:`~thor_drake.model.SOLE_DEPTH` (3.5 cm) below it.
- the **load**, a free body welded to the sole at the sensor frame (joint
  :data:`FT_JOINT`), so the weld's reaction is the F/T wrench, as in the
  station.  Its mass is ``load_n / g``, its CoM (the *load point*) is
  above the sole centre at sensor height, 3.5 cm above the sole bottom,
  and its inertia that of a uniform :data:`LOAD_BOX_M` box there.  The
  pair is free to translate and tilt: the load stays vertical (gravity)
  but acts wherever the tilted sole carries it.

The F/T sensor carries ``load_n``; the ground carries that plus the
sole's own weight (6.9 N).  The F/T CoP adds the sole's weight below the
sensor back as the walk metrics do
(:func:`thor_drake.control.walk_metrics.ground_wrench`, which assumes a
level, static sole: at a pitch theta the sole's weight is misplaced by
about 6.9 N x sin(theta), a few millimetres of CoP at 10 degrees under a
300 N load).

Sign conventions: ``pitch_deg`` is the sole's rotation about its own y
axis, positive toe down; ``roll_deg`` about its x axis, positive with the
sole's left (+y) edge up (Drake's roll-pitch-yaw of the sole frame).
"""

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.errors import ThorInputError

#: Name of the weld between the load and the sole (the simulated F/T).
FT_JOINT = "probe_ft"
#: Body names of the probe.
SOLE_BODY = "probe_sole"
LOAD_BODY = "probe_load"
#: The load's inertia is that of a uniform box of this size [m] centred
#: on the load point: the sole's footprint, twice the sole's depth tall.
#: It sets how fast a tipping sole turns, not where it comes to rest.
LOAD_BOX_M = (0.25, 0.14, 0.07)
#: Gravity [m/s^2] (the plant's default field).
GRAVITY = 9.81
#: Largest probe load [N]: about eight times THOR's weight.
MAX_LOAD_N = 5000.0
#: Largest |x|, |y| of the sole centre [m]: the box ground under blocks,
#: steps and gravel is 20 x 20 m about the origin (terrain.GROUND_BOX_SIZE)
#: and the sole must stay on it.
MAX_FOOT_XY_M = 9.5
#: Longest probe simulation [s]; a probe settles in well under a second.
MAX_DURATION_S = 60.0
#: Highest drop [m] of the sole bottom above the terrain.
MAX_DROP_HEIGHT_M = 0.5
#: The sole is at rest while every corner of its bottom moves slower
#: than this [m/s].
SETTLE_SPEED_M_S = 1.0e-3
#: ``rest_speed_max_m_s`` is taken over the last this long of the run [s].
REST_WINDOW_S = 0.5
#: Grid spacing [m] of the sole-bottom points used for the penetration.
PENETRATION_GRID_M = 0.005


@dataclass
class ProbeResult:
    """What :func:`probe_sole` measured at the end of the run.

    Attributes:
        contact_model: the plant's contact model.
        discrete_contact_approximation: "sap", "lagged" or "similar".
        time_step_s: plant step [s].
        foot_xy: sole centre [m] asked for, world x, y.
        foot_yaw_rad: sole yaw [rad] asked for.
        load_n: vertical load on the F/T sensor [N].
        load_point: where the load acts, in words.
        pitch_deg: sole pitch [deg], positive toe down.
        roll_deg: sole roll [deg], positive left edge up.
        penetration_max_m: how deep [m] the terrain reaches into the
            sole, at worst over a :data:`PENETRATION_GRID_M` grid on the
            sole's bottom face: the larger of the unloaded terrain height
            (``TerrainInfo.height_at``) above a grid point and a grid
            point's depth inside any terrain geometry (SceneGraph signed
            distance, which also sees gravel stones); 0 if the terrain
            stays below the sole bottom.  A rigid ground under a compliant
            pad gives the pad's compression; an edge or a stone between
            point-contact spheres gives its height inside the sole.
        sinkage_m: unloaded terrain height under the sole centre
            (``TerrainInfo.height_at``) minus the height of the sole
            bottom's centre [m]: positive sunk, negative held above (on a
            stone, tipped on an edge).  Gravel stones are not in
            ``height_at``.
        normal_force_n: world-z contact force on the sole [N] (contact
            results); ``load_n`` plus the sole's weight at rest.
        ft_normal_force_n: normal force [N] of the F/T wrench with the
            sole's weight below the sensor added back.
        cop_contact_xy: CoP [m], world x, y, on the sole-bottom plane,
            from the contact results (point pairs at their contact
            points; hydroelastic surfaces with their force and moment at
            the centroid); None without contact.
        cop_ft_xy: CoP [m] from the F/T wrench (the walk metrics'
            ``ground_wrench`` and ``foot_cop``); None if the corrected
            normal force is not positive.
        contact_force_by_geometry_n: world-z contact force on the sole [N]
            per terrain geometry name (e.g. ``terrain_cinder_block_0``).
        settle_time_s: time [s] after which every sole corner stays slower
            than :data:`SETTLE_SPEED_M_S`; None if it never settles.
        rest_speed_max_m_s: fastest sole corner [m/s] over the last
            :data:`REST_WINDOW_S` (the whole run if shorter).
        duration_s: simulated time [s].
        wall_time_s: wall time [s] of the simulation alone (no build).
        t: sample times [s] (every plant step; not in the JSON).
        corner_speed: fastest sole corner [m/s] at each sample (not in
            the JSON).
    """

    contact_model: str
    discrete_contact_approximation: str
    time_step_s: float
    foot_xy: list
    foot_yaw_rad: float
    load_n: float
    load_point: str
    pitch_deg: float
    roll_deg: float
    penetration_max_m: float
    sinkage_m: float
    normal_force_n: float
    ft_normal_force_n: float
    cop_contact_xy: list | None
    cop_ft_xy: list | None
    contact_force_by_geometry_n: dict
    settle_time_s: float | None
    rest_speed_max_m_s: float
    duration_s: float
    wall_time_s: float
    t: np.ndarray = field(repr=False, default=None)
    corner_speed: np.ndarray = field(repr=False, default=None)

    def to_json(self) -> dict:
        """The result as JSON-ready data (no sample arrays)."""
        out = dataclasses.asdict(self)
        del out["t"], out["corner_speed"]
        return out


LOAD_POINT = ("load CoM above the sole centre at F/T sensor height, "
              f"{model.SOLE_DEPTH:g} m above the sole bottom")


def _finite(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ThorInputError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(v):
        raise ThorInputError(f"{name} must be finite, got {value}")
    return v


def _within(name, value, lo, hi, unit):
    v = _finite(name, value)
    if not lo <= v <= hi:
        raise ThorInputError(
            f"{name} must be in [{lo:g}, {hi:g}] {unit}, got {value}")
    return v


def check_probe_inputs(x, y, yaw, load_n, duration_s, drop_height_m,
                       names=None):
    """Checked floats (x, y, yaw, load, duration, drop height).

    Args:
        names: the names to use in messages, default the argument names
            (the CLI passes its flags).

    Raises:
        ThorInputError: a value is not finite or out of range.
    """
    n = names or dict(x="x", y="y", yaw="yaw", load_n="load_n",
                      duration_s="duration_s",
                      drop_height_m="drop_height_m")
    x = _within(n["x"], x, -MAX_FOOT_XY_M, MAX_FOOT_XY_M, "m")
    y = _within(n["y"], y, -MAX_FOOT_XY_M, MAX_FOOT_XY_M, "m")
    yaw = _finite(n["yaw"], yaw)
    load_n = _finite(n["load_n"], load_n)
    if not 0 < load_n <= MAX_LOAD_N:
        raise ThorInputError(
            f"{n['load_n']} must be > 0 and <= {MAX_LOAD_N:g} N, got "
            f"{load_n}")
    duration_s = _finite(n["duration_s"], duration_s)
    if not 0 < duration_s <= MAX_DURATION_S:
        raise ThorInputError(
            f"{n['duration_s']} must be > 0 and <= {MAX_DURATION_S:g} s, "
            f"got {duration_s}")
    drop = _within(n["drop_height_m"], drop_height_m, 0.0,
                   MAX_DROP_HEIGHT_M, "m")
    return x, y, yaw, load_n, duration_s, drop


@functools.lru_cache(maxsize=8)
def _sole_template(contact_model, sole_fields):
    """THOR's left sole as the station builds it: (spatial inertia,
    [(shape, X_BG, proximity properties)], (mass, CoM) below the F/T
    sensor)."""
    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from thor_drake.control.walk_metrics import sole_load_below_sensor
    from thor_drake.world.terrain import FootMaterial, SoleContact

    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    robot = model.add_thor(plant, "sim")
    model.set_sole_contact(plant, scene_graph, robot, contact_model,
                           FootMaterial(), SoleContact(*sole_fields))
    body = plant.GetBodyByName(cv.SOLE_BODIES["left"], robot)
    inspector = scene_graph.model_inspector()
    frame = plant.GetBodyFrameIdOrThrow(body.index())
    geometry = []
    for gid in inspector.GetGeometries(frame, Role.kProximity):
        geometry.append((inspector.GetShape(gid).Clone(),
                         inspector.GetPoseInFrame(gid),
                         inspector.GetProximityProperties(gid)))
    M = body.default_spatial_inertia()
    plant.Finalize()
    below = sole_load_below_sensor(plant, robot)[0]
    return M, geometry, below


def _bottom_grid():
    """(3, N) points of the sole bottom face in the sole frame."""
    c = model.SOLE_CORNERS
    xs = np.arange(c[0].min(), c[0].max() + 1e-9, PENETRATION_GRID_M)
    ys = np.arange(c[1].min(), c[1].max() + 1e-9, PENETRATION_GRID_M)
    X, Y = np.meshgrid(xs, ys)
    return np.vstack([X.ravel(), Y.ravel(),
                      np.full(X.size, -model.SOLE_DEPTH)])


def _build(scenario, load_n):
    """The probe diagram: (diagram, plant, scene_graph, handles dict)."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import (AddMultibodyPlant,
                                         MultibodyPlantConfig)
    from pydrake.multibody.tree import (SpatialInertia, UnitInertia,
                                        WeldJoint)
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from thor_drake.world.terrain import FootMaterial, add_terrain

    p = scenario.plant
    M_sole, geometry, below = _sole_template(
        p.contact_model, tuple(tuple(v) if isinstance(v, list) else v
                               for v in dataclasses.astuple(p.sole)))
    b = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=p.time_step, contact_model=p.contact_model,
        discrete_contact_approximation=p.discrete_contact_approximation,
        use_sampled_output_ports=False), b)
    plant.set_name("plant")
    instance = plant.AddModelInstance("probe")
    sole = plant.AddRigidBody(SOLE_BODY, instance, M_sole)
    mass = load_n / GRAVITY
    p_LoLcm = [model.SOLE_CENTER_XY[0], model.SOLE_CENTER_XY[1], 0.0]
    M_load = SpatialInertia(mass, p_LoLcm,
                            UnitInertia.SolidBox(*LOAD_BOX_M)
                            .ShiftFromCenterOfMass(-np.array(p_LoLcm)))
    load = plant.AddRigidBody(LOAD_BODY, instance, M_load)
    weld = plant.AddJoint(WeldJoint(FT_JOINT, load.body_frame(),
                                    sole.body_frame(), RigidTransform()))
    for i, (shape, X_BG, props) in enumerate(geometry):
        plant.RegisterCollisionGeometry(sole, X_BG, shape,
                                        f"probe_sole_collision_{i}", props)
    terrain = add_terrain(plant, scene_graph, scenario.terrain,
                          random_seed=scenario.random_seed,
                          foot=FootMaterial(),
                          contact_model=p.contact_model)
    plant.Finalize()
    logger = LogVectorOutput(plant.get_state_output_port(), b,
                             publish_period=p.time_step)
    diagram = b.Build()
    return diagram, plant, scene_graph, dict(
        sole=sole, load=load, weld=weld, terrain=terrain, logger=logger,
        below=below)


def _corner_speeds(x_log, plant, load):
    """(N) fastest sole-bottom corner [m/s] of each logged state."""
    q0 = load.floating_positions_start()
    v0 = plant.num_positions() + load.floating_velocities_start_in_v()
    quat = x_log[q0:q0 + 4].T
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    w, xq, yq, zq = quat.T
    R = np.empty((len(w), 3, 3))
    R[:, 0] = np.stack([1 - 2 * (yq * yq + zq * zq), 2 * (xq * yq - w * zq),
                        2 * (xq * zq + w * yq)], axis=1)
    R[:, 1] = np.stack([2 * (xq * yq + w * zq), 1 - 2 * (xq * xq + zq * zq),
                        2 * (yq * zq - w * xq)], axis=1)
    R[:, 2] = np.stack([2 * (xq * zq - w * yq), 2 * (yq * zq + w * xq),
                        1 - 2 * (xq * xq + yq * yq)], axis=1)
    omega = x_log[v0:v0 + 3].T
    vel = x_log[v0 + 3:v0 + 6].T
    r = np.einsum("nij,jk->nik", R, model.SOLE_CORNERS)  # (N, 3, 4)
    v_c = vel[:, :, None] + np.cross(omega[:, :, None], r, axis=1)
    return np.linalg.norm(v_c, axis=1).max(axis=1)


def _start_height(terrain, footprint):
    """Unloaded terrain heights [m] under the footprint points (3, N):
    ``height_at``, and the top corner of every gravel stone near them."""
    for px, py in footprint[:2].T:
        yield terrain.height_at(px, py)
    lo, hi = footprint[:2].min(axis=1), footprint[:2].max(axis=1)
    for piece in terrain.gravel_pieces:
        half = 0.5 * np.asarray(piece.size)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1)
                            for sy in (-1, 1) for sz in (-1, 1)]) * half
        p_W = piece.X_WP.multiply(corners.T)
        if np.all(p_W[:2].max(axis=1) >= lo) and \
                np.all(p_W[:2].min(axis=1) <= hi):
            yield float(p_W[2].max())


def _settle_time(t, speed):
    moving = np.flatnonzero(speed >= SETTLE_SPEED_M_S)
    if len(moving) == 0:
        return float(t[0]) if len(t) else 0.0
    if moving[-1] == len(t) - 1:
        return None
    return float(t[moving[-1] + 1])


def _contact_wrench(plant, scene_graph, plant_ctx, sole, X_WS):
    """Contact results on the sole: ([torque; force] of the ground on the
    sole at the sensor, sole frame), world-z force per terrain geometry."""
    inspector = scene_graph.model_inspector()
    results = plant.get_contact_results_output_port().Eval(plant_ctx)
    p_WSo = X_WS.translation()
    tau_W, f_W = np.zeros(3), np.zeros(3)
    by_geometry = {}
    sole_index = sole.index()

    def add(f_on_sole, p_app, tau_app, other_gid):
        nonlocal tau_W, f_W
        f_W = f_W + f_on_sole
        tau_W = tau_W + tau_app + np.cross(p_app - p_WSo, f_on_sole)
        # The ground of a terrain with fixed geometry is on a welded body
        # of the terrain model instance: its name comes scoped.
        name = inspector.GetName(other_gid).rpartition("::")[2]
        by_geometry[name] = by_geometry.get(name, 0.0) + float(f_on_sole[2])

    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        f_on_b = np.asarray(info.contact_force())
        pair = info.point_pair()
        if info.bodyB_index() == sole_index:
            add(f_on_b, np.asarray(info.contact_point()), np.zeros(3),
                pair.id_A)
        elif info.bodyA_index() == sole_index:
            add(-f_on_b, np.asarray(info.contact_point()), np.zeros(3),
                pair.id_B)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        s = info.contact_surface()
        F = info.F_Ac_W()  # on body A (geometry M), at the centroid
        body_M = plant.GetBodyFromFrameId(inspector.GetFrameId(s.id_M()))
        sign, other = ((1.0, s.id_N()) if body_M.index() == sole_index
                       else (-1.0, s.id_M()))
        add(sign * np.asarray(F.translational()), np.asarray(s.centroid()),
            sign * np.asarray(F.rotational()), other)
    R_SW = X_WS.rotation().inverse()
    wrench = np.concatenate([R_SW @ tau_W, R_SW @ f_W])
    return wrench, float(f_W[2]), by_geometry


def _cop_world(X_WS, wrench):
    """World xy of the CoP on the sole bottom of a [torque; force] ground
    wrench at the sensor (sole frame), or None if it pushes no load."""
    from thor_drake.metrics import foot_cop

    if not wrench[5] > 0:
        return None
    return [float(v) for v in X_WS.multiply(
        foot_cop(wrench, model.SOLE_DEPTH))[0:2]]


def _penetration(scene_graph, sg_ctx, X_WS, probe_geometry, height_at):
    query = scene_graph.get_query_output_port().Eval(sg_ctx)
    pts = X_WS.multiply(_bottom_grid())
    deepest = max(0.0, max(height_at(px, py) - pz for px, py, pz in pts.T))
    for k in range(pts.shape[1]):
        for d in query.ComputeSignedDistanceToPoint(pts[:, k], 0.0):
            if d.id_G not in probe_geometry and -d.distance > deepest:
                deepest = -d.distance
    return float(deepest)


def probe_sole(scenario, x, y, yaw=0.0, load_n=300.0, *,
               duration_s=1.0, drop_height_m=0.005) -> ProbeResult:
    """Drops a loaded THOR sole on ``scenario``'s terrain.

    Args:
        scenario: a validated :class:`thor_drake.scenario.Scenario`; its
            ``plant`` block (contact model, discrete approximation, time
            step, sole pad), ``terrain`` and ``random_seed`` are used.
        x, y: world position [m] of the sole centre (the middle of the
            0.25 x 0.14 m bottom face), |x|, |y| <= ``MAX_FOOT_XY_M``.
        yaw: sole heading [rad] (its toe along (cos yaw, sin yaw)).
        load_n: vertical load [N] on the F/T sensor, in (0, MAX_LOAD_N];
            its point of action is :data:`LOAD_POINT`.
        duration_s: simulated time [s], in (0, MAX_DURATION_S].
        drop_height_m: the level sole starts with its bottom this far
            above the highest unloaded terrain point under its footprint
            (``TerrainInfo.height_at`` on the penetration grid, and the
            gravel stones there), at rest.

    Returns:
        A :class:`ProbeResult` of the final state.

    Raises:
        ThorInputError: a value is not finite or out of range.
    """
    from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
    from pydrake.systems.analysis import Simulator

    from thor_drake.control.walk_metrics import ground_wrench
    from thor_drake.station import quiet_drake_warnings

    x, y, yaw, load_n, duration_s, drop_height_m = check_probe_inputs(
        x, y, yaw, load_n, duration_s, drop_height_m)
    with quiet_drake_warnings():
        diagram, plant, scene_graph, h = _build(scenario, load_n)
        context = diagram.CreateDefaultContext()
    plant_ctx = plant.GetMyMutableContextFromRoot(context)
    sg_ctx = scene_graph.GetMyContextFromRoot(context)
    sole, load, terrain = h["sole"], h["load"], h["terrain"]

    R_WS = RotationMatrix.MakeZRotation(yaw)
    center_S = np.array([model.SOLE_CENTER_XY[0], model.SOLE_CENTER_XY[1],
                         0.0])
    footprint = (np.array([x, y, 0.0])[:, None]
                 + R_WS.matrix() @ (_bottom_grid() - center_S[:, None]))
    top = max(_start_height(terrain, footprint))
    p_WS = (np.array([x, y, top + drop_height_m + model.SOLE_DEPTH])
            - R_WS @ center_S)
    plant.SetFreeBodyPose(plant_ctx, load, RigidTransform(R_WS, p_WS))

    simulator = Simulator(diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration_s)
    wall = time.perf_counter() - start

    log = h["logger"].FindLog(context)
    t, speed = log.sample_times(), _corner_speeds(log.data(), plant, load)
    X_WS = plant.EvalBodyPoseInWorld(plant_ctx, sole)
    wrench_c, fz, by_geometry = _contact_wrench(
        plant, scene_graph, plant_ctx, sole, X_WS)
    F = plant.get_reaction_forces_output_port().Eval(plant_ctx)[
        int(h["weld"].index())]
    # F_CJc_Jc: the load's force on the sole at the sensor, sole frame;
    # negated it is the sensor wrench of the station.
    sensor = -F.get_coeffs()          # [torque; force]
    ground = ground_wrench(sensor, *h["below"])
    rpy = RollPitchYaw(X_WS.rotation())
    center_W = X_WS.multiply(np.array([center_S[0], center_S[1],
                                       -model.SOLE_DEPTH]))
    probe_geometry = set(plant.GetCollisionGeometriesForBody(sole))
    rest = t >= t[-1] - REST_WINDOW_S
    return ProbeResult(
        contact_model=scenario.plant.contact_model,
        discrete_contact_approximation=(
            scenario.plant.discrete_contact_approximation),
        time_step_s=scenario.plant.time_step,
        foot_xy=[x, y], foot_yaw_rad=yaw, load_n=load_n,
        load_point=LOAD_POINT,
        pitch_deg=math.degrees(rpy.pitch_angle()),
        roll_deg=math.degrees(rpy.roll_angle()),
        penetration_max_m=_penetration(scene_graph, sg_ctx, X_WS,
                                       probe_geometry, terrain.height_at),
        sinkage_m=float(terrain.height_at(center_W[0], center_W[1])
                        - center_W[2]),
        normal_force_n=fz, ft_normal_force_n=float(ground[5]),
        cop_contact_xy=_cop_world(X_WS, wrench_c),
        cop_ft_xy=_cop_world(X_WS, ground),
        contact_force_by_geometry_n=by_geometry,
        settle_time_s=_settle_time(t, speed),
        rest_speed_max_m_s=float(speed[rest].max()),
        duration_s=duration_s, wall_time_s=wall, t=t, corner_speed=speed)


# --------------------------------------------------------------------------
# Command line: thor-drake terrain probe.
# --------------------------------------------------------------------------

def add_parser(subparsers) -> None:
    """``thor-drake terrain probe`` (see thor_drake.cli)."""
    p = subparsers.add_parser(
        "terrain", help="terrain tools",
        description="Terrain tools.")
    sub = p.add_subparsers(dest="terrain_command", metavar="TERRAIN_COMMAND")
    sub.required = True
    r = sub.add_parser(
        "probe", help="drop one loaded sole on a scenario's terrain",
        description="Drops one THOR sole, under a vertical load on its F/T "
        "sensor, on the scenario's terrain (the station's terrain, seed "
        "and sole contact: plant.contact_model, "
        "plant.discrete_contact_approximation, plant.time_step, "
        "plant.sole) and prints how it settles as JSON: pitch_deg, "
        "roll_deg, penetration_max_m, sinkage_m, normal_force_n, "
        "cop_contact_xy (contact results), cop_ft_xy (the F/T wrench), "
        "settle_time_s.  The load acts at its CoM, above the sole centre "
        f"at sensor height, {model.SOLE_DEPTH:g} m above the sole bottom.")
    r.add_argument("scenario", metavar="SCENARIO.yaml",
                   help="scenario file (its plant, terrain and random_seed "
                   "are used)")
    r.add_argument("--foot-x", type=float, required=True, metavar="X",
                   help="world x (m) of the sole centre (the middle of the "
                   "0.25 x 0.14 m sole bottom)")
    r.add_argument("--foot-y", type=float, required=True, metavar="Y",
                   help="world y (m) of the sole centre")
    r.add_argument("--foot-yaw", type=float, default=0.0, metavar="RAD",
                   help="sole heading (rad), the toe along (cos, sin) of it; "
                   "default 0 (toe along +x)")
    r.add_argument("--load-n", type=float, required=True, metavar="F",
                   help="vertical load (N) on the F/T sensor, > 0 and "
                   f"<= {MAX_LOAD_N:g}; the ground carries it plus the "
                   "sole's 0.7 kg")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.key=value",
                   help="override a scenario field, type-checked "
                   "(repeatable), e.g. --set plant.contact_model=point")
    r.add_argument("--duration", type=float, default=1.0, metavar="S",
                   help="simulated time (s), default 1.0, at most "
                   f"{MAX_DURATION_S:g}")
    r.add_argument("--drop-height", type=float, default=0.005, metavar="M",
                   help="start height (m) of the level sole bottom above "
                   "the highest terrain point under it, default 0.005")
    r.add_argument("--out", metavar="OUT.json", default=None,
                   help="also write the JSON to this file (atomically)")
    r.add_argument("--json", action="store_true",
                   help="print the result as JSON (the default output)")
    r.set_defaults(func=_probe_main)


def _probe_main(args) -> int:
    import json
    import sys

    from thor_drake.io import check_writable, write_json
    from thor_drake.scenario import load_scenario

    check_probe_inputs(
        args.foot_x, args.foot_y, args.foot_yaw, args.load_n, args.duration,
        args.drop_height,
        names=dict(x="--foot-x", y="--foot-y", yaw="--foot-yaw",
                   load_n="--load-n", duration_s="--duration",
                   drop_height_m="--drop-height"))
    if args.out is not None and args.out != "-":
        check_writable(args.out)
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    result = probe_sole(scenario, args.foot_x, args.foot_y, args.foot_yaw,
                        args.load_n, duration_s=args.duration,
                        drop_height_m=args.drop_height).to_json()
    if args.out is not None:
        write_json(args.out, result)
    if args.out != "-":
        json.dump(result, sys.stdout, indent=2, sort_keys=True)
        print()
    return 0
