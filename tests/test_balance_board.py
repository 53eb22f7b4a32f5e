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
    """(t, hinge angle [rad], pelvis origin in the board frame [m, (3, n)],
    torso tilt from vertical [rad]) at every logged sample."""
    built, ctx = result.built, result.context
    plant, info = built.info.plant, built.info.terrain
    log = built.loggers["state"].FindLog(ctx)
    t, X = log.sample_times(), log.data()
    hinge = plant.GetJointByName(info.balance_board_joint)
    board = plant.GetBodyByName(info.balance_board_body)
    pelvis = plant.GetBodyByName("pelvis")
    torso = plant.GetBodyByName("torso")
    pc = plant.CreateDefaultContext()
    p_BP = np.zeros((3, len(t)))
    tilt = np.zeros(len(t))
    for i in range(len(t)):
        plant.SetPositionsAndVelocities(pc, X[:, i])
        X_WB = plant.EvalBodyPoseInWorld(pc, board)
        p_BP[:, i] = X_WB.inverse() @ plant.EvalBodyPoseInWorld(
            pc, pelvis).translation()
        R = plant.EvalBodyPoseInWorld(pc, torso).rotation().matrix()
        tilt[i] = math.acos(min(1.0, R[2, 2]))
    return t, X[hinge.position_start()], p_BP, tilt


@pytest.mark.slow
def test_thor_stands_on_the_balance_board_through_the_push():
    """The board tips forward onto its stop under the off-centre stance;
    the push from the front swings it over to the other stop; THOR does
    not fall, the stop holds (the hinge stays within +-12 deg), the pelvis
    stays over the board and the torso is upright again at the end."""
    from thor_drake.run import run

    s = load_scenario(SCENARIO)
    result = run(scenario=s)
    m = result.metrics
    assert m["fell"] is False, m["fell_reason"]
    t, th, p_BP, tilt = board_series(result)
    stop = math.radians(s.terrain.max_tilt_deg)
    tol = math.radians(0.2)
    before = (t > 0.5) & (t < s.push.time_s)
    after = t >= s.push.time_s
    # On its forward stop (the sole centres are 3.5 cm ahead of the hinge).
    assert np.all(th[before] > stop - tol)
    # The push moves the board: over to the other stop, 24 deg.
    assert th[after].min() < -(stop - tol)
    # The stop holds: never beyond it.
    assert np.max(np.abs(th)) < stop + tol
    # The pelvis stays over the board (the board frame: x along its length
    # across the hinge, y along the hinge).
    assert np.max(np.abs(p_BP[0])) < 0.5 * s.terrain.length
    assert np.max(np.abs(p_BP[1])) < 0.5 * s.terrain.width
    # Upright at the end, on one of the stops.
    assert tilt[-1] < math.radians(5.0)
    assert abs(th[-1]) > stop - tol
