"""The walking acceptance figures (docs/walking.md), shared by the walking
system tests: every step walked without a fall, the pelvis within
``final_tol`` of the final stance, the true DCM within 2 cm RMS and 6 cm
peak of the reference, touchdowns detected within 60 ms of the true
contact and never before it."""


def check_completed(m, *, final_tol=0.05):
    """The walk itself: every step without a fall, ended in ``final``
    within ``final_tol`` of the final stance, no touchdown before contact."""
    assert not m["fell"], m["fell_reason"]
    assert m["steps_completed"] == m["steps_planned"], m["steps"]
    assert m["walk_mode_final"] == "final"
    assert m["final_position_error_m"] < final_tol
    assert m["touchdowns_before_contact"] == 0


def check_walk(m, *, final_tol=0.05):
    check_completed(m, final_tol=final_tol)
    assert m["qp_failures"] == 0
    assert m["dcm_error_rms_m"] < 0.02
    assert m["dcm_error_max_m"] < 0.06
    assert m["touchdown_latency_ms_max"] <= 60.0
