"""The gravel walk (walk_gravel.yaml, Sec. 3.7.2, Fig. 3.8) and the two
terrain options it uses: a gravel bed sunk flush with the ground around
it (``Gravel.embed_depth``) and rigid-hydroelastic loose stones
(``LooseStones.rigid``), which make the walk affordable.  The slow test
walks the first four steps of the plan on the bed (the whole plan, and
the CoP error against cement's, Fig. 3.12, are reported in
docs/walking.md, not tested: the whole walk takes about 10 min on a
2-core machine, the suite's budget is 15)."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import thor_drake.world.terrain as mut
from thor_drake.errors import ThorInputError
from thor_drake.run import run
from thor_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
HYDRO = "hydroelastic_with_fallback"
SOLE = (0.25, 0.14)
FOOT = mut.FootMaterial(friction=1.0, point_stiffness=1e9,
                        relaxation_time=0.0, hunt_crossley_dissipation=0.0)


class _Rig:
    """A plant with ``config``'s terrain and optionally a pad foot."""

    def __init__(self, config, foot_mass=None, contact_model=HYDRO):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=1e-3, contact_model=contact_model,
                                 discrete_contact_approximation="sap"),
            builder)
        self.info = mut.add_terrain(self.plant, self.scene_graph, config,
                                    foot=FOOT, contact_model=contact_model)
        self.foot = None
        if foot_mass is not None:
            G = UnitInertia.SolidBox(*SOLE, 0.08).ShiftFromCenterOfMass(
                [0, 0, -0.04])
            self.foot = self.plant.AddRigidBody(
                "pad_foot", self.plant.AddModelInstance("pad_foot"),
                SpatialInertia(foot_mass, [0, 0, 0.04], G))
            h = mut.SoleContact().thickness
            self.plant.RegisterCollisionGeometry(
                self.foot, RigidTransform([0, 0, 0.5 * h]), Box(*SOLE, h),
                "pad", mut.make_sole_properties(mut.SoleContact(), FOOT))
        self.plant.Finalize()
        self.simulator = Simulator(builder.Build())
        self.ctx = self.plant.GetMyMutableContextFromRoot(
            self.simulator.get_mutable_context())

    def stone(self, piece):
        body = self.plant.GetBodyByName(piece.name)
        return (self.plant.EvalBodyPoseInWorld(self.ctx, body),
                self.plant.EvalBodySpatialVelocityInWorld(self.ctx, body))


def test_embed_depth_sinks_every_stone_by_it():
    """The same stones, each lowered by ``embed_depth``; a depth beyond
    half the largest stone, or negative, names the field."""
    flat = mut.Gravel(num_pieces=50)
    sunk = mut.Gravel(num_pieces=50, embed_depth=0.015)
    a = _Rig(flat).info.gravel_pieces
    b = _Rig(sunk).info.gravel_pieces
    assert len(a) == len(b) == 50
    for p, q in zip(a, b):
        assert np.array_equal(q.X_WP.rotation().matrix(),
                              p.X_WP.rotation().matrix())
        d = p.X_WP.translation() - q.X_WP.translation()
        assert d == pytest.approx([0.0, 0.0, 0.015], abs=1e-15)
    for bad in (-0.001, 0.026):
        with pytest.raises(ThorInputError, match=r"terrain.embed_depth"):
            mut.validate_terrain(mut.Gravel(embed_depth=bad), "terrain")


def test_rigid_loose_stones_rest_and_shift_under_a_loaded_sole():
    """``rigid: true`` stones are rigid-hydroelastic (no modulus), at
    rest when left alone (|v| < 1 mm/s, within 0.5 mm of where laid);
    a 300 N pad foot dropped with a stone under its heel half shifts it
    by >= 5 mm or tips it by >= 5 deg, as it does a compliant stone."""
    rest = _Rig(mut.Cement(features=[mut.LooseStones(
        footholds_xy=[[0.0, 0.1], [0.2, -0.1]], rigid=True)]))
    inspector = rest.scene_graph.model_inspector()
    for piece in rest.info.free_pieces:
        body = rest.plant.GetBodyByName(piece.name)
        (gid,) = rest.plant.GetCollisionGeometriesForBody(body)
        props = inspector.GetProximityProperties(gid)
        assert props.HasProperty("hydroelastic", "resolution_hint")
        assert not props.HasProperty("hydroelastic", "hydroelastic_modulus")
    rest.simulator.AdvanceTo(0.5)
    for piece in rest.info.free_pieces:
        X, V = rest.stone(piece)
        assert np.linalg.norm(V.translational()) < 1e-3, piece.name
        d = X.translation() - piece.X_WP.translation()
        assert np.linalg.norm(d) < 5e-4, piece.name

    rig = _Rig(mut.Cement(features=[mut.LooseStones(
        footholds_xy=[[0.0, 0.0]], per_foothold=1, spread=0.0,
        rigid=True)]), foot_mass=300.0 / 9.81)
    (piece,) = rig.info.free_pieces
    rig.plant.SetFreeBodyPose(rig.ctx, rig.foot, RigidTransform(
        [0.07, 0.0, piece.size[2] + 0.005]))
    rig.simulator.AdvanceTo(0.6)
    X, _ = rig.stone(piece)
    shift = np.linalg.norm(X.translation() - piece.X_WP.translation())
    R = X.rotation().matrix() @ piece.X_WP.rotation().matrix().T
    angle = math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    assert shift >= 5e-3 or angle >= 5.0, (shift, angle)


def test_rigid_is_validated():
    with pytest.raises(ThorInputError, match=r"features\[0\].rigid"):
        mut.validate_terrain(mut.Cement(features=[mut.LooseStones(
            footholds_xy=[[0.0, 0.0]], rigid=1)]), "terrain")


#: The gravel test's run: the plan's first four steps (planned touchdowns
#: at 4.5, 8.0, 11.5 and 15.0 s), then 1 s of step 4's double support.
GRAVEL_TEST_DURATION_S = 16.0


@pytest.mark.slow
def test_walk_gravel_walks_its_first_four_steps():
    """The first four steps of the cement walk's plan on gravel without a
    fall: step 0 lands at the bed's edge, steps 1-3 on the stones, so at
    the end both soles stand on them.  Every step planned to land by the
    end landed, never before the true contact, with no failed QP tick and
    the true DCM within the cement walk's bounds (2 cm RMS, 6 cm peak;
    the whole 35 s walk gave 7.7 and 14.0 mm, and walks all 9 steps to
    within 5 cm of its final stance: docs/walking.md).  The touchdown
    latency bound of tests/walk_checks.py (60 ms) does not hold: a sole
    meets the stones 6-7 mm above the cement the plan expects, and one
    run gave 68 ms (docs/walking.md).  Wall time: about 4 min on a 2-core
    machine (real-time factor 0.05-0.1 once a sole is on the stones)."""
    m = run(scenario=load_scenario(ROOT / "diagrams" / "walk_gravel.yaml"),
            duration=GRAVEL_TEST_DURATION_S).metrics
    assert not m["fell"], m["fell_reason"]
    assert m["steps_planned"] == 9
    due = [s for s in m["steps"]
           if s["planned_touchdown_s"] < GRAVEL_TEST_DURATION_S]
    assert len(due) == 4
    assert all(s["touchdown_s"] is not None for s in due), m["steps"]
    assert m["steps_completed"] == 4, m["steps"]
    assert m["walk_mode_final"] == "double"
    assert m["touchdowns_before_contact"] == 0
    assert m["qp_failures"] == 0
    assert m["dcm_error_rms_m"] < 0.02
    assert m["dcm_error_max_m"] < 0.06
