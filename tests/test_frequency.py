"""thor_drake.analysis.frequency: linearization and frequency figures."""

import math

import numpy as np
import pytest
import scipy.signal
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize, LinearSystem

from thor_drake.actuation import sea, sea_diagrams
from thor_drake.analysis import frequency as mut
from thor_drake.errors import ThorInputError


def _series(a1=0.5, a2=0.8, dt=1e-3):
    b = DiagramBuilder()
    s1 = b.AddSystem(LinearSystem([[a1]], [[1.0]], [[2.0]], [[0.0]], dt))
    s2 = b.AddSystem(LinearSystem([[a2]], [[1.0]], [[1.0]], [[3.0]], dt))
    b.Connect(s1.get_output_port(), s2.get_input_port())
    b.ExportInput(s1.get_input_port(), "u")
    b.ExportOutput(s2.get_output_port(), "y")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    d.get_input_port().FixValue(ctx, [0.0])
    return d, ctx


def test_multi_group_linearize_matches_hand_algebra():
    """Two discrete LinearSystems in series (2 state groups, which Drake's
    Linearize refuses): A = [[a1, 0], [2, a2]], B = [1, 0], C = [6, 1],
    D = 0."""
    d, ctx = _series()
    assert ctx.num_discrete_state_groups() == 2
    lin = mut.linearize(d, ctx, "u", "y")
    np.testing.assert_allclose(lin.A, [[0.5, 0.0], [2.0, 0.8]])
    np.testing.assert_allclose(lin.B, [[1.0], [0.0]])
    np.testing.assert_allclose(lin.C, [[6.0, 1.0]])
    np.testing.assert_allclose(lin.D, [[0.0]])
    assert lin.time_period == pytest.approx(1e-3)


def test_multi_group_route_equals_drake_linearize():
    """On a single-group system (the SeaBank alone) our AutoDiff route and
    Drake's Linearize give identical matrices."""
    cfg = sea.SeaConfig(num_actuators=2).linearizable()
    d, _ = sea_diagrams.make_open_loop(cfg)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("motor_current").FixValue(ctx, [0.0, 0.0])
    ours = mut._linearize_multi_group(d, ctx, 0, 0, 1e-6)
    ref = Linearize(d, ctx)
    for a, b in ((ours.A, ref.A()), (ours.B, ref.B()), (ours.C, ref.C()),
                 (ours.D, ref.D())):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_not_an_equilibrium_raises():
    d, ctx = _series()
    d.get_input_port().FixValue(ctx, [1.0])
    with pytest.raises(ThorInputError, match="equilibrium"):
        mut.linearize(d, ctx, "u", "y")
    mut.linearize(d, ctx, "u", "y", equilibrium_check_tolerance=np.inf)


def test_unknown_port_raises():
    d, ctx = _series()
    with pytest.raises(ThorInputError, match="nope"):
        mut.linearize(d, ctx, "nope", "y")


def test_response_and_figures_of_known_second_order():
    """zeta = 1/sqrt(2): -3 dB exactly at omega_n, no peak; zeta = 0.1:
    peak 1/(2 zeta sqrt(1 - zeta^2)) at omega_n sqrt(1 - 2 zeta^2)."""
    f = np.linspace(0.01, 100, 200001)
    wn = 2 * math.pi * 10
    for zeta in (1 / math.sqrt(2), 0.1):
        lti = scipy.signal.lti([wn ** 2], [1, 2 * zeta * wn, wn ** 2])
        ss = lti.to_ss()
        model = mut.LinearModel(ss.A, ss.B, ss.C, ss.D, 0.0)
        h = mut.frequency_response(model, f)
        _, h_ref = scipy.signal.freqresp(lti, w=2 * math.pi * f)
        np.testing.assert_allclose(h, h_ref, rtol=1e-9)
        if zeta > 0.5:
            assert mut.bandwidth_hz(f, h) == pytest.approx(10.0, rel=1e-4)
            assert mut.resonant_peak(f, h)[0] == pytest.approx(0, abs=1e-6)
        else:
            peak, fp = mut.resonant_peak(f, h)
            assert 10 ** (peak / 20) == pytest.approx(
                1 / (2 * zeta * math.sqrt(1 - zeta ** 2)), rel=1e-4)
            assert fp == pytest.approx(10 * math.sqrt(1 - 2 * zeta ** 2),
                                       rel=1e-3)


def test_discrete_response_matches_scipy_dfreqresp():
    d, ctx = _series()
    lin = mut.linearize(d, ctx, "u", "y")
    f = np.linspace(1, 400, 50)
    h = mut.frequency_response(lin, f)
    _, h_ref = scipy.signal.dfreqresp(lin.dlti(), w=2 * math.pi * f * 1e-3)
    np.testing.assert_allclose(h, h_ref, rtol=1e-9)


def test_margins_of_known_loops():
    """L = 1/(s(s+1)): phase margin 51.83 deg at 0.786 rad/s, no phase
    crossover.  L = 4/(s+1)^3: phase crossover at sqrt(3) rad/s, gain
    margin 20 log10(2) = 6.02 dB."""
    w = np.logspace(-2, 2, 200001)
    s = 1j * w
    f = w / (2 * math.pi)
    m = mut.margins(f, 1 / (s * (s + 1)))
    wc = math.sqrt((math.sqrt(5) - 1) / 2)
    assert m["gain_crossover_hz"] * 2 * math.pi == pytest.approx(wc,
                                                                 rel=1e-4)
    assert m["phase_margin_deg"] == pytest.approx(
        180 - 90 - math.degrees(math.atan(wc)), abs=0.01)
    assert math.isnan(m["gain_margin_db"])
    m = mut.margins(f, 4 / (s + 1) ** 3)
    assert m["phase_crossover_hz"] * 2 * math.pi == pytest.approx(
        math.sqrt(3), rel=1e-3)
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(2), abs=0.01)


def test_save_bode(tmp_path):
    f = np.logspace(0, 2, 50)
    h = 1 / (1 + 1j * f / 10)
    out = tmp_path / "bode.png"
    mut.save_bode(out, f, [("lp", h)], title="t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ThorInputError):
        mut.save_bode(tmp_path / "missing" / "x.png", f, [("lp", h)])
