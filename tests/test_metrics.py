"""Run metrics: fall criteria, time windows, QP counts, the quiet stand and
the documentation table (docs/metrics.md)."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from thor_drake import cli
from thor_drake import conventions as cv
from thor_drake import metrics as mut
from thor_drake.errors import ThorInputError
from thor_drake.scenario import MetricsConfig, load_scenario

REPO = Path(__file__).resolve().parent.parent
STAND = REPO / "diagrams" / "stand.yaml"
STAND_DOUBLE = REPO / "diagrams" / "stand_double.yaml"


def _run(path, duration, overrides=()):
    from thor_drake.run import run

    return run(scenario=load_scenario(path, overrides=list(overrides)),
               duration=duration)


# ---------------------------------------------------------------------------
# Geometry helpers

def test_signed_distance_and_foot_cop():
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert mut.signed_distance_to_polygon([0.5, 0.5], square) == \
        pytest.approx(0.5)
    assert mut.signed_distance_to_polygon([0.9, 0.5], square) == \
        pytest.approx(0.1)
    assert mut.signed_distance_to_polygon([1.3, 0.5], square) == \
        pytest.approx(-0.3)
    assert mut.signed_distance_to_polygon([2.0, 2.0], square) == \
        pytest.approx(-np.sqrt(2))
    # A point force f at (px, py, -d) below the sensor: torque = r x f.
    r = np.array([0.05, -0.02, -0.035])
    f = np.array([10.0, -5.0, 500.0])
    cop = mut.foot_cop(np.concatenate([np.cross(r, f), f]))
    np.testing.assert_allclose(cop, r, atol=1e-12)


# ---------------------------------------------------------------------------
# detect_fall on synthetic samples

def _standing(n=101, dt=0.01):
    t = np.arange(n) * dt
    return dict(t=t, non_foot=np.zeros(n, bool),
                pelvis_height=np.full(n, 0.78), torso_tilt=np.zeros(n),
                sole_contact=np.ones((2, n), bool))


def test_detect_fall_standing_is_not_a_fall():
    assert mut.detect_fall(**_standing(), config=MetricsConfig()) == \
        (None, None)


@pytest.mark.parametrize("reason, edit", [
    ("non_foot_contact", lambda d: d["non_foot"].__setitem__(40, True)),
    ("pelvis_low", lambda d: d["pelvis_height"].__setitem__(40, 0.49)),
    ("pelvis_high", lambda d: d["pelvis_height"].__setitem__(40, 1.21)),
    ("torso_tilt", lambda d: d["torso_tilt"].__setitem__(
        40, math.radians(46))),
])
def test_detect_fall_names_each_criterion(reason, edit):
    d = _standing()
    edit(d)
    assert mut.detect_fall(**d, config=MetricsConfig()) == \
        (pytest.approx(0.40), reason)


def test_detect_fall_thresholds_are_the_config_fields():
    d = _standing()
    d["pelvis_height"][40] = 0.6
    d["torso_tilt"][50] = math.radians(30)
    assert mut.detect_fall(**d, config=MetricsConfig()) == (None, None)
    cfg = MetricsConfig(fall_pelvis_height_min_m=0.65)
    assert mut.detect_fall(**d, config=cfg)[1] == "pelvis_low"
    cfg = MetricsConfig(fall_torso_tilt_rad=math.radians(20))
    assert mut.detect_fall(**d, config=cfg) == (pytest.approx(0.5),
                                                "torso_tilt")


def test_detect_fall_airborne_after_touchdown_only():
    """No sole contact for more than 0.2 s after the first touchdown is a
    fall; the initial drop before touchdown and a 0.2 s hop are not."""
    d = _standing()
    d["sole_contact"][:, :30] = False         # dropping until 0.30 s
    d["sole_contact"][:, 50:70] = False       # last contact 0.49, 0.20 s
    assert mut.detect_fall(**d, config=MetricsConfig()) == (None, None)
    d["sole_contact"][:, 70:80] = False       # airborne 0.49 -> 0.79 s
    assert mut.detect_fall(**d, config=MetricsConfig()) == \
        (pytest.approx(0.70), "airborne")
    # One sole in contact is support.
    d["sole_contact"][0, 50:80] = True
    assert mut.detect_fall(**d, config=MetricsConfig()) == (None, None)


def test_detect_fall_reports_the_first_criterion():
    d = _standing()
    d["torso_tilt"][60:] = 1.0
    d["non_foot"][70:] = True
    d["pelvis_height"][30] = 1.5
    assert mut.detect_fall(**d, config=MetricsConfig()) == \
        (pytest.approx(0.30), "pelvis_high")


@pytest.mark.parametrize("override, message", [
    ("metrics.fall_pelvis_height_min_m=-0.1",
     "metrics.fall_pelvis_height_min_m must be >= 0"),
    ("metrics.fall_pelvis_height_max_m=0.4",
     "metrics.fall_pelvis_height_max_m must be greater"),
    ("metrics.fall_torso_tilt_rad=0", "metrics.fall_torso_tilt_rad"),
    ("metrics.fall_torso_tilt_rad=4", "metrics.fall_torso_tilt_rad"),
    ("metrics.fall_airborne_s=0.001", "metrics.fall_airborne_s"),
    ("metrics.sample_period_s=0", "metrics.sample_period_s"),
])
def test_metrics_config_ranges(override, message):
    with pytest.raises(ThorInputError, match=message):
        load_scenario(STAND, overrides=[override])


# ---------------------------------------------------------------------------
# Time windows

def test_duration_shorter_than_settle_time_is_an_input_error(capsys,
                                                             tmp_path):
    out = tmp_path / "m.json"
    code = cli.main(["run", str(STAND), "--duration", "0.5",
                     "--metrics", str(out)])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert err.startswith("thor-drake: error: duration 0.5 s is shorter "
                          "than metrics.settle_time_s 1 s")
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    # The scenario's own simulation_duration is named when it is at fault.
    with pytest.raises(ThorInputError, match="^simulation_duration 0.5 s"):
        _run(STAND, None, ["simulation_duration=0.5"])
    # Exactly the settle time leaves a single steady sample: rejected too.
    with pytest.raises(ThorInputError, match="metrics.settle_time_s"):
        _run(STAND, 1.0)


def test_duration_zero_builds_only_with_null_steady_state_metrics():
    m = _run(STAND, 0.0).metrics
    assert m["steady_state"] is False
    assert m["sim_time_s"] == 0.0
    for key in ("max_torque_ratio", "max_torque_joint",
                "contact_force_z_mean_n", "contact_force_z_over_weight",
                "joint_velocity_rms_max_rad_s"):
        assert m[key] is None, key
    assert m["fell"] is False


# ---------------------------------------------------------------------------
# Falls in simulation

def test_upward_push_20kn_is_a_fall():
    """20 kN up on the torso for 0.1 s launches THOR: fallen (pelvis high
    or airborne), from the push on."""
    m = _run(STAND, 1.8, ["push={body: torso, time_s: 1.1, "
                          "duration_s: 0.1, force_n: [0, 0, 20000]}"]).metrics
    assert m["fell"] is True
    assert m["fell_reason"] in ("pelvis_high", "airborne")
    assert 1.1 < m["fell_time_s"] < 1.6
    assert m["pelvis_height_max_m"] > 1.2


def test_sideways_push_tips_the_torso_over():
    """300 N s to the left at the torso topples the PostureHold stand: the
    torso tilt criterion fires first, after the push started."""
    m = _run(STAND, 2.5, ["push={body: torso, time_s: 1.1, "
                          "duration_s: 0.2, force_n: [0, 1500, 0]}"]).metrics
    assert m["fell"] is True
    assert m["fell_reason"] == "torso_tilt"
    assert 1.1 < m["fell_time_s"] < 2.5
    assert m["torso_tilt_max_rad"] > math.pi / 4


def test_stop_after_fall_ends_a_fallen_run_early():
    """With ``metrics.stop_after_fall_s`` the toppled stand ends that long
    after the first 0.25 s check that sees it fallen, not at its
    duration; the metrics still report the fall.  Unset (the default,
    the test above), a fallen run goes to its end."""
    push = ("push={body: torso, time_s: 1.1, duration_s: 0.2, "
            "force_n: [0, 1500, 0]}")
    m = _run(STAND, 6.0, [push, "metrics.stop_after_fall_s=0.3"]).metrics
    assert m["fell"] is True and m["fell_reason"] == "torso_tilt"
    assert m["stopped_after_fall"] is True
    t_fall = m["fell_time_s"]
    # The first check at or after the fall, plus the 0.3 s wait.
    seen = 0.25 * math.ceil(t_fall / 0.25 - 1e-9)
    assert seen + 0.3 - 1e-6 <= m["sim_time_s"] <= seen + 0.25 + 0.3 + 1e-6
    assert m["sim_time_s"] < 6.0
    with pytest.raises(ThorInputError, match="metrics.stop_after_fall_s"):
        load_scenario(STAND, overrides=["metrics.stop_after_fall_s=-1"])


def test_stop_after_fall_leaves_a_standing_run_alone():
    m = _run(STAND, 1.6, ["metrics.stop_after_fall_s=0.0"]).metrics
    assert m["fell"] is False
    assert m["stopped_after_fall"] is False
    assert m["sim_time_s"] == pytest.approx(1.6)


@pytest.fixture(scope="module")
def quiet_stand():
    return _run(STAND, 4.0)


def test_quiet_stand_does_not_oscillate_or_saturate(quiet_stand):
    """After settling, every joint of stand.yaml stays below half its
    effort limit and the true joint velocities are small (RMS < 0.1 rad/s
    per joint): no limit cycle (3 N m s/rad of shoulder-yaw damping ran
    one at the 40 N m limit from 2.9 s)."""
    built, ctx = quiet_stand.built, quiet_stand.context
    jm = built.info.joint_map
    settle = built.scenario.metrics.settle_time_s
    torque = built.loggers["torque"].FindLog(ctx)
    after = torque.sample_times() >= settle
    ratio = np.abs(torque.data()[:, after]) / jm.effort[:, None]
    worst = np.max(ratio, axis=1)
    assert np.all(worst < 0.5), dict(zip(cv.CONTROLLED_JOINTS, worst))
    xs = built.loggers["state"].FindLog(ctx)
    v = xs.data()[built.info.plant.num_positions() + jm.v_index]
    rms = np.sqrt(np.mean(v[:, xs.sample_times() >= settle] ** 2, axis=1))
    assert np.all(rms < 0.1), dict(zip(cv.CONTROLLED_JOINTS, rms))
    m = quiet_stand.metrics
    assert m["max_torque_ratio"] == pytest.approx(np.max(worst))
    assert m["max_torque_joint"] == cv.CONTROLLED_JOINTS[np.argmax(worst)]
    assert m["joint_velocity_rms_max_rad_s"] == pytest.approx(np.max(rms))


def test_quiet_stand_does_not_fall_and_carries_its_weight(quiet_stand):
    m = quiet_stand.metrics
    assert m["fell"] is False and m["fell_reason"] is None
    assert m["fell_time_s"] is None
    assert m["steady_state"] is True
    assert m["contact_force_z_over_weight"] == pytest.approx(1.0, abs=0.02)
    assert 0.7 < m["pelvis_height_final_m"] < 0.85
    assert m["torso_tilt_max_rad"] < 0.1


def test_contact_monitor_flags_both_soles(quiet_stand):
    """Standing: both soles in contact and carrying the weight, which the
    per-sole forces sum to."""
    from thor_drake.station import CONTACT_SUMMARY

    built, ctx = quiet_stand.built, quiet_stand.context
    log = built.loggers["contact"].FindLog(ctx)
    after = log.sample_times() >= 1.0
    c = log.data()[:, after]
    row = {n: c[i] for i, n in enumerate(CONTACT_SUMMARY)}
    assert np.all(row["contact_left"] == 1.0)
    assert np.all(row["contact_right"] == 1.0)
    assert np.all(row["non_foot_contact"] == 0.0)
    np.testing.assert_allclose(row["force_z_left_n"] + row["force_z_right_n"],
                               row["force_z_n"], rtol=1e-9)
    assert np.all(row["force_z_left_n"] > 200.0)
    assert np.all(row["force_z_right_n"] > 200.0)


# ---------------------------------------------------------------------------
# The whole-body controller's metrics and the documentation table

@pytest.fixture(scope="module")
def stand_double_run():
    """0.8 s of stand_double (120 controller periods, the last one ending
    on a logged sample) with a small push (so the push metrics exist too),
    steady state from 0.4 s."""
    return _run(STAND_DOUBLE, 0.8, [
        "metrics.settle_time_s=0.4",
        "push={time_s: 0.45, duration_s: 0.05, force_n: [20, 0, 0]}"])


def test_qp_status_counts_sum_to_the_ticks(stand_double_run):
    """The status logger samples at t = 0, before the first tick, and at
    the end, one sample more than there are ticks; the counts count
    ticks."""
    built, ctx = stand_double_run.built, stand_double_run.context
    log = built.diagram.GetSubsystemByName("log_wbc_status").FindLog(ctx)
    assert log.sample_times()[0] == 0.0 and log.data()[3, 0] == 0.0
    m = stand_double_run.metrics
    assert log.data().shape[1] == m["qp_ticks"] + 1
    assert m["qp_ticks"] == 120
    assert sum(m["qp_status_counts"].values()) == m["qp_ticks"]
    assert m["qp_status_counts"].get("0", 0) == \
        m["qp_ticks"] - m["qp_failures"]


def _documented_metrics():
    text = (REPO / "docs" / "metrics.md").read_text()
    return set(re.findall(r"^\| `([a-z0-9_]+)` \|", text, re.M))


def test_every_metric_is_documented(stand_double_run, quiet_stand):
    documented = _documented_metrics()
    for m in (stand_double_run.metrics, quiet_stand.metrics):
        missing = sorted(set(m) - documented)
        assert not missing, f"add to docs/metrics.md: {missing}"
    assert "dcm_error_push_max_m" in stand_double_run.metrics


def test_compute_metrics_takes_extra_contributors(quiet_stand):
    """A contributor is a (RunLogs) -> dict; its keys join the metrics."""
    extra = lambda r: {"samples": int(r.t.size)}  # noqa: E731
    m = mut.compute_metrics(quiet_stand.built, quiet_stand.context, 1.0,
                            contributors=[*mut.CONTRIBUTORS, extra])
    assert m["samples"] == 401
    assert m["fell"] is False
