"""THOR model: published specs, limits, variants and conventions."""

import subprocess
import sys

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, Role, Sphere
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from thor_drake import conventions as cv
from thor_drake import model as mut

LEG_BODIES = ("hip_yaw_link", "hip_roll_link", "thigh", "shank",
              "ankle_pitch_link", "ankle_roll_link", "sole")


def make_plant(variant="sim"):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3), builder)
    mi = mut.add_thor(plant, variant)
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, scene_graph, mi


@pytest.fixture(scope="module")
def sim():
    return make_plant("sim")


def test_total_mass_is_60_kg(sim):
    """Sec. 2.3: 60 kg (within 1%)."""
    _, plant, _, mi = sim
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(), [mi])
    assert mass == pytest.approx(60.0, rel=0.01)


@pytest.mark.parametrize("side", ["l", "r"])
def test_leg_mass_is_11_1_kg(sim, side):
    """Sec. 2.5.2: each leg 11.1 kg (within 2%)."""
    _, plant, _, _ = sim
    mass = sum(plant.GetBodyByName(f"{side}_{b}").default_mass()
               for b in LEG_BODIES)
    assert mass == pytest.approx(11.1, rel=0.02)


def _top_of_geometry(shape, X_WG):
    """Highest world z of a box, cylinder or sphere at pose X_WG."""
    R, p = X_WG.rotation().matrix(), X_WG.translation()
    if isinstance(shape, Sphere):
        return p[2] + shape.radius()
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1)
                            for sy in (-1, 1) for sz in (-1, 1)]) * half
        return np.max((corners @ R.T)[:, 2]) + p[2]
    if isinstance(shape, Cylinder):
        axis = R[:, 2]
        radial = np.sqrt(max(0.0, 1 - axis[2] ** 2))
        return p[2] + abs(axis[2]) * shape.length() / 2 + \
            radial * shape.radius()
    raise AssertionError(f"unexpected shape {shape}")


def test_height_is_1_8_m():
    """Sec. 2.3: 1.8 m tall (within 3%), standing straight on the ground."""
    diagram, plant, scene_graph, mi = make_plant("sim")
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    mut.set_standing_state(plant, plant_context,
                           np.zeros(cv.NUM_CONTROLLED), model_instance=mi)
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    tops, bottoms = [], []
    for gid in inspector.GetAllGeometryIds(Role.kIllustration):
        X = query.GetPoseInWorld(gid)
        tops.append(_top_of_geometry(inspector.GetShape(gid), X))
    for gid in inspector.GetAllGeometryIds(Role.kProximity):
        X = query.GetPoseInWorld(gid)
        shape = inspector.GetShape(gid)
        if isinstance(shape, Sphere):
            bottoms.append(X.translation()[2] - shape.radius())
    assert min(bottoms) == pytest.approx(0.0, abs=1e-9)
    assert max(tops) == pytest.approx(1.8, rel=0.03)


def test_variants_have_the_published_dof():
    """34 actuated joints (sim); 36 velocities / 30 actuators (controller,
    Ch. 4); the 12 leg joints for the fixed-base stand."""
    _, sim_plant, _, _ = make_plant("sim")
    assert sim_plant.num_actuators() == 34
    assert sim_plant.num_velocities() == 40
    _, ctrl, _, _ = make_plant("controller")
    assert ctrl.num_velocities() == 36
    assert ctrl.num_actuators() == 30
    names = {ctrl.get_joint_actuator(i).joint().name()
             for i in ctrl.GetJointActuatorIndices()}
    assert names == set(cv.CONTROLLED_JOINTS)
    _, leg, _, _ = make_plant("fixed_leg")
    assert leg.num_velocities() == 12
    names = [leg.get_joint_actuator(i).joint().name()
             for i in leg.GetJointActuatorIndices()]
    assert set(names) == set(cv.LEG_JOINTS)
    jm = mut.JointMap.make(leg, cv.LEG_JOINTS)
    np.testing.assert_array_equal(jm.v_index, np.arange(12))


def test_controller_and_sim_models_have_the_same_mass_and_com():
    """Welding the hands keeps their mass: the controller model's CoM equals
    the simulation model's at the same posture."""
    out = []
    for variant in ("sim", "controller"):
        _, plant, _, mi = make_plant(variant)
        ctx = plant.CreateDefaultContext()
        mut.set_standing_state(plant, ctx, model_instance=mi)
        out.append((plant.CalcTotalMass(ctx, [mi]),
                    plant.CalcCenterOfMassPositionInWorld(ctx, [mi])))
    assert out[0][0] == pytest.approx(out[1][0], rel=1e-12)
    np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-12)


TABLE_2_1 = {  # deg, left leg
    "hip_yaw": (-20, 45), "hip_roll": (-30, 45),
    "ankle_pitch": (-55, 35), "ankle_roll": (-30, 30)}


@pytest.mark.parametrize("suffix", sorted(TABLE_2_1))
def test_table_2_1_joint_limits_and_mirroring(sim, suffix):
    """Table 2.1 ranges on the left leg; mirrored on the right."""
    _, plant, _, _ = sim
    lo, hi = np.radians(TABLE_2_1[suffix])
    left = plant.GetJointByName(f"l_{suffix}")
    right = plant.GetJointByName(f"r_{suffix}")
    assert left.position_lower_limits()[0] == pytest.approx(lo, abs=1e-6)
    assert left.position_upper_limits()[0] == pytest.approx(hi, abs=1e-6)
    if suffix in cv.MIRRORED_SUFFIXES:
        lo, hi = cv.mirror_limits(lo, hi)
    assert right.position_lower_limits()[0] == pytest.approx(lo, abs=1e-6)
    assert right.position_upper_limits()[0] == pytest.approx(hi, abs=1e-6)


def test_inertias_are_physically_valid(sim):
    """Every body: positive mass, inertia positive definite and satisfying
    the triangle inequality (Drake's CouldBePhysicallyValid)."""
    _, plant, _, mi = sim
    for index in plant.GetBodyIndices(mi):
        body = plant.get_body(index)
        M = body.default_spatial_inertia()
        assert body.default_mass() > 0, body.name()
        assert M.IsPhysicallyValid(), body.name()
        I = M.CalcRotationalInertia()
        assert I.CouldBePhysicallyValid(), body.name()
        moments = I.CalcPrincipalMomentsOfInertia()
        assert np.all(moments > 0), body.name()
        assert moments[0] + moments[1] >= moments[2] - 1e-12, body.name()


def test_nominal_com_height_and_single_support_height_reachable(sim):
    """CoM about 0.80 m in the nominal crouch; 0.85 m (single support, Sec.
    4.6) reachable with the knees still bent."""
    _, plant, _, mi = sim
    ctx = plant.CreateDefaultContext()

    def com_z(crouch):
        mut.set_standing_state(plant, ctx,
                               mut.nominal_joint_positions(crouch),
                               model_instance=mi)
        return plant.CalcCenterOfMassPositionInWorld(ctx, [mi])[2]

    assert com_z(mut.NOMINAL_CROUCH) == pytest.approx(0.80, abs=0.005)
    straight = com_z(0.0)
    assert straight > 0.85 + 0.02
    # Knee angle (2 x crouch) still > 20 deg at 0.85 m.
    crouches = np.linspace(0, mut.NOMINAL_CROUCH, 200)
    z = np.array([com_z(c) for c in crouches])
    crouch_085 = np.interp(0.85, z[::-1], crouches[::-1])
    assert np.degrees(2 * crouch_085) > 20.0


def test_feet_have_four_corner_spheres_spanning_the_sole(sim):
    """4 contact points per foot (8 in all, Sec. 3.5.2) at the corners of a
    0.25 m x 0.14 m sole."""
    diagram, plant, scene_graph, mi = sim
    inspector = scene_graph.model_inspector()
    for foot in cv.FEET:
        body = plant.GetBodyByName(cv.SOLE_BODIES[foot])
        ids = plant.GetCollisionGeometriesForBody(body)
        assert len(ids) == 4
        p = np.array([inspector.GetPoseInFrame(g).translation()
                      for g in ids])
        assert all(isinstance(inspector.GetShape(g), Sphere) for g in ids)
        assert np.ptp(p[:, 0]) == pytest.approx(0.25)
        assert np.ptp(p[:, 1]) == pytest.approx(0.14)
        assert np.ptp(p[:, 2]) == pytest.approx(0.0)


def test_sensor_frames_exist(sim):
    """The pelvis AHRS frame and the F/T welds between ankle and sole."""
    _, plant, _, _ = sim
    assert plant.GetFrameByName(cv.AHRS_FRAME).body().name() == \
        cv.PELVIS_BODY
    for foot in cv.FEET:
        joint = plant.GetJointByName(cv.FT_WELD_JOINTS[foot])
        assert joint.type_name() == "weld"
        assert joint.child_body().name() == cv.SOLE_BODIES[foot]
        assert "ankle_roll" in joint.parent_body().name()


def test_joint_map_matches_the_conventions(sim):
    """The port order of every joint vector is conventions.CONTROLLED_JOINTS
    and each entry maps to its own joint and actuator."""
    _, plant, _, mi = sim
    jm = mut.JointMap.make(plant, model_instance=mi)
    assert jm.names == cv.CONTROLLED_JOINTS
    assert len(set(jm.q_index)) == 30 and len(set(jm.actuator_index)) == 30
    for i, name in enumerate(jm.names):
        joint = plant.GetJointByName(name)
        assert jm.q_index[i] == joint.position_start()
        assert jm.effort[i] > 0


def test_committed_urdf_is_generated_from_its_source(tmp_path):
    """models/thor/thor.urdf is exactly what make_thor_urdf.py writes."""
    out = tmp_path / "thor.urdf"
    subprocess.run([sys.executable, str(mut.MODEL_DIR / "make_thor_urdf.py"),
                    "--out", str(out)], check=True)
    assert out.read_text() == mut.URDF_PATH.read_text()


def test_unknown_variant_is_a_clear_error():
    from pydrake.multibody.plant import MultibodyPlant

    from thor_drake.errors import ThorInputError

    with pytest.raises(ThorInputError, match="unknown THOR variant"):
        mut.add_thor(MultibodyPlant(1e-3), "tiny")


def test_leg_effort_limits_are_the_actuation_geometry_capacity(sim):
    """The URDF's leg effort limits are the peak torque the SEAs can exert
    through the mechanisms (2225 N, Table 2.2), within 1 N m rounding."""
    from thor_drake.actuation.mechanisms import joint_effort_limits

    _, plant, _, mi = sim
    jm = mut.JointMap.make(plant, model_instance=mi)
    limits = joint_effort_limits()
    for name in cv.LEG_JOINTS:
        assert jm.effort[jm.names.index(name)] == pytest.approx(
            limits[name], abs=0.5), name
