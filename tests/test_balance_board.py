"""THOR on the balance board (Fig. 3.13, left): diagrams/balance_board.yaml
runs stand_double.yaml's controller on a board on a free hinge."""

import math
from pathlib import Path

import numpy as np
import pytest

from thor_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"
SCENARIO = DIAGRAMS / "balance_board.yaml"


def test_balance_board_runs_stand_doubles_controller_and_pose():
    """The controller knows nothing of the board: the controller block,
    plant, actuation and start pose are stand_double.yaml's; the terrain
    is a free-hinged board; a push is configured."""
    board = load_scenario(SCENARIO)
    flat = load_scenario(DIAGRAMS / "stand_double.yaml")
    assert board.controller == flat.controller
    assert board.plant == flat.plant
    assert board.actuation == flat.actuation
    assert board.initial == flat.initial
    assert type(board.terrain).__name__ == "BalanceBoard"
    assert board.terrain.hinge_stiffness == 0.0
    assert board.push is not None and any(board.push.force_n)


def board_series(result):
    """At every logged sample: t, the hinge angle [rad], the pelvis origin
    in the board frame [m, (3, n)], each sole's tilt against the board
    [rad, (2, n)] and the torso's tilt from vertical [rad]."""
    from thor_drake import conventions as cv

    built, ctx = result.built, result.context
    plant, info = built.info.plant, built.info.terrain
    robot = built.info.robot_instance
    log = built.loggers["state"].FindLog(ctx)
    t, X = log.sample_times(), log.data()
    hinge = plant.GetJointByName(info.balance_board_joint)
    board = plant.GetBodyByName(info.balance_board_body)
    pelvis = plant.GetBodyByName("pelvis", robot)
    torso = plant.GetBodyByName("torso", robot)
    soles = [plant.GetBodyByName(cv.SOLE_BODIES[f], robot) for f in cv.FEET]
    pc = plant.CreateDefaultContext()
    p_BP = np.zeros((3, len(t)))
    sole_tilt = np.zeros((2, len(t)))
    tilt = np.zeros(len(t))
    for i in range(len(t)):
        plant.SetPositionsAndVelocities(pc, X[:, i])
        X_WB = plant.EvalBodyPoseInWorld(pc, board)
        p_BP[:, i] = X_WB.inverse() @ plant.EvalBodyPoseInWorld(
            pc, pelvis).translation()
        z_B = X_WB.rotation().matrix()[:, 2]
        for k, sole in enumerate(soles):
            z_S = plant.EvalBodyPoseInWorld(pc, sole).rotation().matrix()[
                :, 2]
            sole_tilt[k, i] = math.acos(min(1.0, z_S @ z_B))
        R = plant.EvalBodyPoseInWorld(pc, torso).rotation().matrix()
        tilt[i] = math.acos(min(1.0, R[2, 2]))
    return t, X[hinge.position_start()], p_BP, sole_tilt, tilt


@pytest.mark.slow
def test_thor_stands_on_the_balance_board_through_the_push():
    """The board tips forward onto its stop under the off-centre stance;
    the push from the front lifts it off the stop, but not as far as the
    other stop, and THOR brings it back.  THOR does not fall, the soles
    stay flat on the board, the pelvis stays over it, every QP solves and
    the torso is upright at the end."""
    from thor_drake.run import run

    s = load_scenario(SCENARIO)
    result = run(scenario=s)
    m = result.metrics
    assert m["fell"] is False, m["fell_reason"]
    assert m["qp_failures"] == 0
    t, th, p_BP, sole_tilt, tilt = board_series(result)
    stop = math.radians(s.terrain.max_tilt_deg)
    tol = math.radians(0.2)
    before = (t > 0.5) & (t < s.push.time_s)
    after = t >= s.push.time_s
    # On its forward stop (the sole centres are 3.5 cm ahead of the hinge).
    assert np.all(th[before] > stop - tol)
    # The push moves the board: more than 2 deg off the stop ...
    assert th[after].min() < stop - math.radians(2.0)
    # ... but within the stops, and back on the forward one at the end.
    assert th[after].min() > -stop + tol
    assert np.max(np.abs(th)) < stop + tol
    assert np.all(th[t > t[-1] - 0.5] > stop - tol)
    # The soles ride the board flat: no heel or toe lifts off it.
    assert sole_tilt.max() < math.radians(2.0)
    # The pelvis stays over the board (the board frame: x along its length
    # across the hinge, y along the hinge).
    assert np.max(np.abs(p_BP[0])) < 0.5 * s.terrain.length
    assert np.max(np.abs(p_BP[1])) < 0.5 * s.terrain.width
    assert tilt[-1] < math.radians(5.0)
