"""Meshcat recordings (thor_drake.viz.recording): what lands in the page.

The standalone page carries the scene and the animation as base64 msgpack
commands; a small msgpack reader below decodes them, so the tests check
what the browser will replay rather than what the Python side meant to
send.
"""

import base64
import logging
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from thor_drake import conventions as cv
from thor_drake.run import make_meshcat, run
from thor_drake.scenario import load_scenario
from thor_drake.viz import recording as mut

REPO = Path(__file__).resolve().parent.parent
STAND = str(REPO / "diagrams" / "stand.yaml")
PERIOD = 1.0 / 32.0
PUSH = "push={time_s: 0.25, duration_s: 0.125, force_n: [150, 0, 0]}"
DURATION = 0.5


# --------------------------------------------------------------------------
# A minimal msgpack reader (the subset Meshcat's commands use).
# --------------------------------------------------------------------------

def _unpack(b, i):
    t = b[i]
    if t <= 0x7f:
        return t, i + 1
    if t >= 0xe0:
        return t - 0x100, i + 1
    if 0x80 <= t <= 0x8f:
        return _unpack_map(b, i + 1, t & 0x0f)
    if 0x90 <= t <= 0x9f:
        return _unpack_list(b, i + 1, t & 0x0f)
    if 0xa0 <= t <= 0xbf:
        n = t & 0x1f
        return b[i + 1:i + 1 + n].decode(), i + 1 + n
    simple = {0xc0: None, 0xc2: False, 0xc3: True}
    if t in simple:
        return simple[t], i + 1
    if t == 0xca:
        return struct.unpack(">f", b[i + 1:i + 5])[0], i + 5
    if t == 0xcb:
        return struct.unpack(">d", b[i + 1:i + 9])[0], i + 9
    sized = {0xcc: 1, 0xcd: 2, 0xce: 4, 0xcf: 8,
             0xd0: 1, 0xd1: 2, 0xd2: 4, 0xd3: 8}
    if t in sized:
        w = sized[t]
        return int.from_bytes(b[i + 1:i + 1 + w], "big",
                              signed=t >= 0xd0), i + 1 + w
    lengths = {0xc4: 1, 0xc5: 2, 0xc6: 4, 0xd9: 1, 0xda: 2, 0xdb: 4,
               0xdc: 2, 0xdd: 4, 0xde: 2, 0xdf: 4}
    if t in lengths:
        w = lengths[t]
        n = int.from_bytes(b[i + 1:i + 1 + w], "big")
        s = i + 1 + w
        if t in (0xdc, 0xdd):
            return _unpack_list(b, s, n)
        if t in (0xde, 0xdf):
            return _unpack_map(b, s, n)
        raw = b[s:s + n]
        return (raw.decode() if t >= 0xd9 else bytes(raw)), s + n
    ext = {0xd4: 1, 0xd5: 2, 0xd6: 4, 0xd7: 8, 0xd8: 16}
    if t in ext:
        n = ext[t]
        return ("ext", b[i + 1], bytes(b[i + 2:i + 2 + n])), i + 2 + n
    if t in (0xc7, 0xc8, 0xc9):
        w = {0xc7: 1, 0xc8: 2, 0xc9: 4}[t]
        n = int.from_bytes(b[i + 1:i + 1 + w], "big")
        s = i + 1 + w
        return ("ext", b[s], bytes(b[s + 1:s + 1 + n])), s + 1 + n
    raise ValueError(f"msgpack type byte {t:#x}")


def _unpack_list(b, i, n):
    out = []
    for _ in range(n):
        v, i = _unpack(b, i)
        out.append(v)
    return out, i


def _unpack_map(b, i, n):
    out = {}
    for _ in range(n):
        k, i = _unpack(b, i)
        out[k], i = _unpack(b, i)
    return out, i


def page_commands(html):
    """The Meshcat commands embedded in a StaticHtml page, in order."""
    pattern = r'fetch\("data:application/octet-binary;base64,([^"]*)"\)'
    return [_unpack(base64.b64decode(m.group(1)), 0)[0]
            for m in re.finditer(pattern, html)]


def tracks(commands):
    """{(path, property): [(frame, value), ...]} of the animation."""
    out = {}
    for c in commands:
        if c["type"] != "set_animation":
            continue
        for a in c["animations"]:
            for tr in a["clip"]["tracks"]:
                out[(a["path"], tr["name"].lstrip("."))] = [
                    (k["time"], k["value"]) for k in tr["keys"]]
    return out


# --------------------------------------------------------------------------
# Runs.
# --------------------------------------------------------------------------

def _record(tmp_path, *overrides, name="run.html"):
    scenario = load_scenario(STAND, overrides=(
        f"visualization.publish_period_s={PERIOD}",
        f"metrics.sample_period_s={PERIOD}",
        "metrics.settle_time_s=0.2") + overrides)
    out = tmp_path / name
    result = run(scenario=scenario, duration=DURATION, record=str(out))
    html = out.read_text()
    return result, html, page_commands(html)


@pytest.fixture(scope="module")
def push_run(tmp_path_factory):
    return _record(tmp_path_factory.mktemp("rec"), PUSH)


def _pelvis_positions(result):
    """Logged pelvis positions (one row per sample) and sample times."""
    plant = result.built.info.plant
    pelvis = plant.GetBodyByName(cv.PELVIS_BODY,
                                 result.built.info.robot_instance)
    start = pelvis.floating_positions_start()
    log = result.built.loggers["state"].FindLog(result.context)
    return log.sample_times(), log.data()[start + 4:start + 7].T


def test_camera_keys_move_with_the_pelvis(push_run):
    """The recording keys the follow node at every visualizer frame, and
    each key is the pelvis displacement since t = 0 at that frame."""
    result, _, commands = push_run
    keys = tracks(commands)[(mut.FOLLOW_PATH, "position")]
    frames = np.array([f for f, _ in keys])
    values = np.array([v for _, v in keys])
    assert len(frames) == round(DURATION / PERIOD) + 1
    assert len({tuple(np.round(v, 9)) for v in values}) > 1
    times, pelvis = _pelvis_positions(result)
    by_frame = {int(round(t / PERIOD)): p for t, p in zip(times, pelvis)}
    expected = np.array([by_frame[f] - by_frame[0] for f in frames])
    np.testing.assert_allclose(values, expected, atol=1e-9)
    # The push moved the pelvis forward by centimetres, not micrometres.
    assert values[-1][0] > 0.01


def test_camera_starts_in_a_three_quarter_front_view(push_run):
    """Camera in front of THOR (+x), to one side (y), a little above the
    pelvis, looking at the pelvis."""
    result, _, commands = push_run
    times, pelvis = _pelvis_positions(result)
    target = [c["value"] for c in commands if c["type"] == "set_target"]
    position = [c["value"] for c in commands if c["type"] == "set_property"
                and c["path"] == "/Cameras/default/rotated/<object>"
                and c["property"] == "position"]
    assert target and position

    def drake(v):  # three.js y-up -> Drake z-up
        return np.array([v[0], -v[2], v[1]])

    np.testing.assert_allclose(drake(target[-1]), pelvis[0], atol=1e-9)
    offset = drake(position[-1]) - pelvis[0]
    assert offset[0] > 0.5 and abs(offset[1]) > 0.5 and offset[2] > 0.1
    # The page's static state of the follow node is zero, so that the
    # camera starts where it was placed.
    follow = [c for c in commands if c["type"] == "set_transform"
              and c["path"] == mut.FOLLOW_PATH]
    assert follow and np.allclose(follow[-1]["matrix"][12:15], 0.0)


def test_page_moves_the_camera_with_the_follow_node(push_run):
    _, html, _ = push_run
    script = html[html.rindex("<script>"):]
    assert '["Cameras", "follow"]' in script
    assert "viewer.controls.target.add" in script
    assert "viewer.camera.position.add" in script
    assert script.index("</script>") < script.index("</body>")


def test_push_arrow_visible_only_while_the_push_acts(push_run):
    _, _, commands = push_run
    keys = tracks(commands)
    visible = keys[(mut.PUSH_PATH, "visible")]
    on = [f for f, v in visible if v]
    t0, t1 = 0.25, 0.25 + 0.125
    assert on == [f for f, _ in visible if t0 <= f * PERIOD < t1]
    assert len(on) == 4
    # While it acts, the arrow's +z (its direction) is the force's (+x).
    for _, (x, y, z, w) in keys[(mut.PUSH_PATH, "quaternion")]:
        z_axis = [2 * (x * z + w * y), 2 * (y * z - w * x),
                  1 - 2 * (x * x + y * y)]
        np.testing.assert_allclose(z_axis, [1, 0, 0], atol=1e-12)
    drawn = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"{mut.PUSH_PATH}/head", f"{mut.PUSH_PATH}/shaft"} <= drawn


def test_grid_and_axes_hidden(push_run):
    _, _, commands = push_run
    hidden = {c["path"] for c in commands if c["type"] == "set_property"
              and c["property"] == "visible" and c["value"] is False}
    assert {"/Grid", "/Axes"} <= hidden


def test_recording_without_push_logs_no_listening_line(tmp_path, capfd,
                                                       caplog):
    """A file-only recording says nothing about a Meshcat server, and a
    run without a push draws no push arrow.  (Under pytest, Drake's log
    lines land in caplog; on a console, on stderr.)"""
    caplog.set_level(logging.INFO, logger="drake")
    _, html, commands = _record(tmp_path)
    out, err = capfd.readouterr()
    logged = " ".join(r.getMessage() for r in caplog.records)
    for text in (out, err, logged):
        assert "listening" not in text.lower()
        assert "localhost:" not in text
    assert mut.PUSH_PATH not in html
    assert (mut.FOLLOW_PATH, "position") in tracks(commands)


@pytest.mark.slow
def test_cli_recording_prints_no_listening_line(tmp_path):
    """The same through the command line, where Drake logs to stderr."""
    import subprocess
    import sys

    out = tmp_path / "cli.html"
    proc = subprocess.run(
        [sys.executable, "-m", "thor_drake.cli", "run", STAND,
         "--duration", "0.0625", "--set", "metrics.settle_time_s=0",
         "--record", str(out)],
        capture_output=True, text=True, check=True)
    assert out.stat().st_size > 0
    assert "listening" not in (proc.stdout + proc.stderr).lower()


def test_make_meshcat_restores_the_drake_log_level():
    logger = logging.getLogger("drake")
    before = logger.level
    make_meshcat()
    assert logger.level == before
    logger.setLevel(logging.ERROR)
    try:
        make_meshcat()
        assert logger.level == logging.ERROR
    finally:
        logger.setLevel(before)
