"""The cement walk through the SEA chain (walk_cement_sea.yaml): the QP's
torques over the 500 Hz bus to the joint impedance controllers, the 2 kHz
force loops and the series elastic actuators of the legs.  The same
acceptance figures as the ideal walk (tests/test_walk.py): every step
without a fall, the pelvis within 5 cm of the final stance, the true DCM
within 2 cm RMS and 6 cm peak of the reference, touchdowns within 60 ms of
the true contact and never before it; and the estimator's pelvis within
5 cm of the truth at the end.  Its own file, so that the suite's workers
run it beside the others (35 s simulated at about 0.2x real time)."""

from pathlib import Path

import pytest

from thor_drake.run import run
from thor_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_walk_cement_sea_walks_every_step():
    m = run(scenario=load_scenario(
        ROOT / "diagrams" / "walk_cement_sea.yaml")).metrics
    assert not m["fell"], m["fell_reason"]
    assert m["steps_planned"] == 9
    assert m["steps_completed"] == m["steps_planned"], m["steps"]
    assert m["walk_mode_final"] == "final"
    assert m["qp_failures"] == 0
    assert m["final_position_error_m"] < 0.05
    assert m["dcm_error_rms_m"] < 0.02
    assert m["dcm_error_max_m"] < 0.06
    assert m["touchdowns_before_contact"] == 0
    assert m["touchdown_latency_ms_max"] <= 60.0
    assert m["estimator_drift_m"] < 0.05
    assert m["late_touchdowns"] == 0
