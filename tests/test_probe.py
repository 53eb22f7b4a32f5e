"""Tests of thor_drake.world.probe: one loaded THOR sole dropped on a
terrain, through probe_sole (and the CLI for input handling).

Every probe below loads the F/T sensor with LOAD_N = 300 N (about half of
THOR's weight, one foot in double support) at the probe's load point: the
load's CoM above the sole centre at sensor height, 3.5 cm above the sole
bottom.  The sole is the station's (0.7 kg, 0.25 x 0.14 m); the plant is
the scenario default (1 ms, SAP) with the contact model named in each test,
hydroelastic_with_fallback unless said otherwise.
"""

import json
import math

import numpy as np
import pytest

import thor_drake.world.probe as mut
from thor_drake import cli
from thor_drake.control.walk_metrics import GRAVITY
from thor_drake.errors import ThorInputError
from thor_drake.scenario import load_scenario

HYDRO = "hydroelastic_with_fallback"
LOAD_N = 300.0
SOLE_MASS_KG = 0.7   # models/thor/thor.urdf, l_sole
#: A 0.15 m block whose -x face (the edge, along y) is at x = EDGE_X.
EDGE_X = 0.3
BLOCK = ("!CinderBlocks {blocks: [{center_xy: [0.5, 0.0], "
         "size_xy: [0.4, 0.4], height: 0.15}]}")
#: A 3 cm stone (a 3 cm cube Block) 4 cm behind a sole centred at the
#: origin, toe along +x.
STONE = ("!CinderBlocks {blocks: [{center_xy: [-0.04, 0.0], "
         "size_xy: [0.03, 0.03], height: 0.03}]}")
#: The first (only) block of either terrain: the block, or the stone.
BLOCK_NAME = STONE_NAME = "terrain_cinder_block_0"
GROUND_NAME = "terrain_ground"


def _scenario(contact_model=HYDRO, terrain="!Cement {}", approx="sap"):
    return load_scenario(text=f"""
plant: {{contact_model: {contact_model},
         discrete_contact_approximation: {approx}}}
terrain: {terrain}
""")


def _ground_load():
    """Contact force the ground carries at rest [N]: load plus sole."""
    return LOAD_N + SOLE_MASS_KG * GRAVITY


# --------------------------------------------------------------------------
# Block edge.
# --------------------------------------------------------------------------

def test_sole_centre_onto_block_edge_settles_on_block():
    # 300 N at the load point; sole centre 3.5 cm onto the block (toe on
    # the block, heel 9 cm over the edge).  The pad rocks on the edge for
    # about 2 s before it comes to rest (docs/terrain.md), hence 3 s.
    r = mut.probe_sole(_scenario(terrain=BLOCK), EDGE_X + 0.035, 0.0, 0.0,
                       LOAD_N, duration_s=3.0)
    assert r.settle_time_s is not None
    assert abs(r.pitch_deg) < 2.0
    forces = r.contact_force_by_geometry_n
    assert forces.get(GROUND_NAME, 0.0) == 0.0
    assert forces[BLOCK_NAME] == pytest.approx(_ground_load(), rel=1e-2)
    # The CoP sits under the load: inside the part of the sole on the
    # block, and at the load point's x.
    assert EDGE_X < r.cop_contact_xy[0] < EDGE_X + 0.16
    assert r.cop_contact_xy[0] == pytest.approx(EDGE_X + 0.035, abs=2e-3)


def test_sole_centre_short_of_block_edge_tips_toward_floor():
    # 300 N at the load point; sole centre 3.5 cm short of the edge (toe
    # 9 cm onto the block): the load is beyond the edge, so the sole
    # pivots heel-down off the block.
    r = mut.probe_sole(_scenario(terrain=BLOCK), EDGE_X - 0.035, 0.0, 0.0,
                       LOAD_N, duration_s=0.3)
    assert r.pitch_deg < -20.0


def test_point_contact_sole_pitches_heel_down_through_block_edge():
    # The old four-sphere sole (contact_model point), 300 N at the load
    # point, centre 3.5 cm onto the block: only the toe spheres find the
    # block, the heel spheres drop to the floor, and the block edge ends
    # up inside the sole, deeper than the sole block's 3.5 cm.
    r = mut.probe_sole(_scenario("point", BLOCK), EDGE_X + 0.035, 0.0, 0.0,
                       LOAD_N, duration_s=1.0)
    assert r.settle_time_s is not None
    # Heel spheres on the floor, toe spheres on the block top:
    # sin(pitch) = 0.15 / 0.25 between the sphere centres.
    assert r.pitch_deg == pytest.approx(-math.degrees(math.asin(0.6)),
                                        abs=0.5)
    forces = r.contact_force_by_geometry_n
    assert forces[GROUND_NAME] > 0.3 * LOAD_N
    assert forces[BLOCK_NAME] > 0.3 * LOAD_N
    assert r.penetration_max_m > 0.05


# --------------------------------------------------------------------------
# Stone.
# --------------------------------------------------------------------------

def test_stone_behind_sole_centre_carries_load_and_pitches_sole():
    # 300 N at the load point over a 3 cm stone 4 cm behind the sole
    # centre: the sole rests on the stone and its toe on the floor.
    r = mut.probe_sole(_scenario(terrain=STONE), 0.0, 0.0, 0.0, LOAD_N,
                       duration_s=1.0)
    forces = r.contact_force_by_geometry_n
    total = sum(forces.values())
    assert total == pytest.approx(_ground_load(), rel=1e-2)
    assert forces[STONE_NAME] >= 0.3 * total
    assert r.pitch_deg >= 5.0           # toe down onto the floor
    assert r.settle_time_s is not None


def test_point_contact_sole_swallows_stone_between_spheres():
    # The four-sphere sole over the same stone (300 N at the load point):
    # the stone lies between the spheres, so the sole sits flat on the
    # floor with the whole stone inside it.
    r = mut.probe_sole(_scenario("point", STONE), 0.0, 0.0, 0.0, LOAD_N,
                       duration_s=0.5)
    assert STONE_NAME not in r.contact_force_by_geometry_n
    assert abs(r.pitch_deg) < 0.1
    assert r.penetration_max_m == pytest.approx(0.03, abs=1e-3)


# --------------------------------------------------------------------------
# CoP and rest on flat cement.
# --------------------------------------------------------------------------

@pytest.mark.parametrize("contact_model", ["point", HYDRO])
def test_ft_cop_matches_contact_cop_on_cement(contact_model):
    # 300 N at the load point, sole centre at (0.3, -0.2), yawed 0.5 rad
    # so a frame error in the F/T path would show.
    x, y = 0.3, -0.2
    r = mut.probe_sole(_scenario(contact_model), x, y, 0.5, LOAD_N,
                       duration_s=0.5)
    ft, contact = np.array(r.cop_ft_xy), np.array(r.cop_contact_xy)
    assert np.linalg.norm(ft - contact) < 5e-3
    # Both under the load point (above the sole centre).
    assert np.linalg.norm(contact - [x, y]) < 2e-3
    assert np.linalg.norm(ft - [x, y]) < 2e-3
    # The F/T normal force with the sole's weight added back is the
    # ground's.
    assert r.ft_normal_force_n == pytest.approx(r.normal_force_n, rel=1e-3)
    assert r.normal_force_n == pytest.approx(_ground_load(), rel=1e-3)


@pytest.mark.parametrize("contact_model", ["point", HYDRO])
def test_sole_at_rest_on_cement_stays_at_rest(contact_model):
    # 300 N at the load point; the sole starts touching (no drop) and must
    # not creep or rattle: every corner slower than 1 mm/s over the last
    # 0.5 s of 1 s, the sole level and sunk by micrometres only.
    r = mut.probe_sole(_scenario(contact_model), 0.0, 0.0, 0.0, LOAD_N,
                       duration_s=1.0, drop_height_m=0.0)
    assert r.rest_speed_max_m_s < 1e-3
    rest = r.t >= r.t[-1] - 0.5
    assert np.all(r.corner_speed[rest] < 1e-3)
    assert abs(r.pitch_deg) < 0.01 and abs(r.roll_deg) < 0.01
    assert 0.0 < r.sinkage_m < 1e-4
    assert r.penetration_max_m == pytest.approx(r.sinkage_m, rel=1e-2)


# --------------------------------------------------------------------------
# Input handling.
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, name", [
    (dict(x=math.nan), "x"),
    (dict(y=math.inf), "y"),
    (dict(x=20.0), "x"),
    (dict(yaw=math.nan), "yaw"),
    (dict(load_n=0.0), "load_n"),
    (dict(load_n=-10.0), "load_n"),
    (dict(load_n=math.nan), "load_n"),
    (dict(load_n=1e6), "load_n"),
    (dict(duration_s=0.0), "duration_s"),
    (dict(drop_height_m=-0.01), "drop_height_m"),
])
def test_bad_probe_input_raises_naming_it(kwargs, name):
    args = dict(x=0.0, y=0.0, yaw=0.0, load_n=LOAD_N)
    opts = dict(duration_s=0.1, drop_height_m=0.0)
    for k, v in kwargs.items():
        (args if k in args else opts)[k] = v
    with pytest.raises(ThorInputError, match=name):
        mut.probe_sole(_scenario(), args["x"], args["y"], args["yaw"],
                       args["load_n"], **opts)


@pytest.mark.parametrize("argv, message", [
    (["--foot-x", "nan", "--foot-y", "0", "--load-n", "300"], "--foot-x"),
    (["--foot-x", "0", "--foot-y", "0", "--load-n", "0"], "--load-n"),
    (["--foot-x", "0", "--foot-y", "0", "--load-n", "300",
      "--set", "plant.no_such_key=1"], "plant.no_such_key"),
    (["--foot-x", "0", "--foot-y", "0", "--load-n", "300",
      "--set", "plant.contact_model=hydroelastic"], "contact_model"),
])
def test_cli_rejects_bad_input_in_one_line(argv, message, capsys):
    code = cli.main(["terrain", "probe", "diagrams/stand.yaml", *argv,
                     "--json"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert err.startswith("thor-drake: error:") and message in err
    assert err.count("\n") == 1


def test_cli_prints_and_writes_the_result(tmp_path, capsys):
    # 100 N at the load point, sole centre at (0.1, 0.05) on cement.
    out = tmp_path / "probe.json"
    code = cli.main(["terrain", "probe", "diagrams/stand.yaml",
                     "--foot-x", "0.1", "--foot-y", "0.05",
                     "--load-n", "100", "--duration", "0.2",
                     "--set", f"plant.contact_model={HYDRO}",
                     "--out", str(out), "--json"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed
    for key in ("contact_model", "pitch_deg", "roll_deg",
                "penetration_max_m", "sinkage_m", "normal_force_n",
                "cop_contact_xy", "cop_ft_xy", "settle_time_s"):
        assert key in printed
    assert printed["contact_model"] == HYDRO
    assert printed["normal_force_n"] == pytest.approx(
        100.0 + SOLE_MASS_KG * GRAVITY, rel=1e-2)
    assert printed["cop_ft_xy"] == pytest.approx([0.1, 0.05], abs=2e-3)
