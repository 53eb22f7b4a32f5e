"""thor_drake.analysis.sysid: H1 estimate and second-order fit (Sec. 2.4.1)."""

import math

import numpy as np
import pytest
import scipy.signal

from thor_drake.analysis import sysid as mut
from thor_drake.errors import ThorInputError


def test_excitation_is_seeded_and_band_limited():
    t, u = mut.excitation(20.0, 2000.0, 2.5, 0.5, seed=5)
    _, u2 = mut.excitation(20.0, 2000.0, 2.5, 0.5, seed=5)
    _, u3 = mut.excitation(20.0, 2000.0, 2.5, 0.5, seed=6)
    np.testing.assert_array_equal(u, u2)
    assert not np.array_equal(u, u3)
    _, noise = mut.excitation(20.0, 2000.0, 0.0, 1.0, seed=5)
    f, p = scipy.signal.welch(noise, fs=2000.0, nperseg=2048)
    assert np.std(noise) == pytest.approx(1.0, rel=1e-6)
    assert p[f > 200].max() < 1e-4 * p[(f > 10) & (f < 140)].mean()


def test_h1_and_fit_recover_a_known_discrete_plant():
    """Table-2.3-like plant (7.08 Hz, zeta 0.27, 226.6 N/A) simulated with
    scipy (no Drake), output noise added, sampled at 400 Hz: the fit
    recovers the parameters within 2 %."""
    fs = 2000.0
    wn, zeta, k = 2 * math.pi * 7.08, 0.27, 226.6
    sysd = scipy.signal.cont2discrete(([k * wn ** 2],
                                       [1, 2 * zeta * wn, wn ** 2]),
                                      1 / fs, method="zoh")
    _, u = mut.excitation(30.0, fs, 2.5, 0.5, seed=1)
    y = scipy.signal.dlsim((sysd[0], sysd[1], 1 / fs), u)[1][:, 0]
    y = y + 2.0 * np.random.default_rng(0).standard_normal(y.size)
    f, H, coh = mut.h1_estimate(u[::5], y[::5], 400.0)
    fit = mut.fit_second_order(f, H, coherence=coh, delay=0.5 / fs)
    assert fit["omega_n_hz"] == pytest.approx(7.08, rel=0.02)
    assert fit["zeta"] == pytest.approx(0.27, rel=0.02)
    assert fit["dc_gain"] == pytest.approx(226.6, rel=0.02)
    # negative check: the same fit on a plant with zeta 0.4 does not
    # report 0.27
    sysd2 = scipy.signal.cont2discrete(([k * wn ** 2],
                                        [1, 2 * 0.4 * wn, wn ** 2]),
                                       1 / fs, method="zoh")
    y2 = scipy.signal.dlsim((sysd2[0], sysd2[1], 1 / fs), u)[1][:, 0]
    f, H2, coh2 = mut.h1_estimate(u[::5], y2[::5], 400.0)
    assert mut.fit_second_order(f, H2, coherence=coh2,
                                delay=0.5 / fs)["zeta"] == (
        pytest.approx(0.4, rel=0.02))


def test_closed_loop_figures_on_known_response():
    f = np.linspace(0, 200, 801)
    wn = 2 * math.pi * 40
    s = 1j * 2 * math.pi * f
    H = wn ** 2 / (s ** 2 + 2 * wn * s / math.sqrt(2) + wn ** 2)
    r = mut.closed_loop_figures(f, H, fmin=0.1, smooth_bins=1)
    assert r["bandwidth_hz"] == pytest.approx(40.0, rel=0.01)
    assert r["peak_db"] == pytest.approx(0.0, abs=0.01)


def test_bad_input():
    with pytest.raises(ThorInputError):
        mut.excitation(0.0, 2000.0, 1.0, 0.0)
    with pytest.raises(ThorInputError):
        mut.excitation(1.0, 200.0, 1.0, 1.0, noise_band_hz=150.0)
    with pytest.raises(ThorInputError):
        mut.h1_estimate(np.zeros(10), np.zeros(11), 400.0)
    with pytest.raises(ThorInputError):
        mut.fit_second_order(np.arange(3.0), np.ones(3))


@pytest.mark.slow
def test_closed_loop_chirp_sysid_near_linearized_bandwidth():
    """Fig. 2.8 procedure (100 N chirp + 150 Hz noise, 400 Hz, H1) on the
    simulated force loop: with friction off the chirp bandwidth is within
    10 % of the linearized one; with friction on it is reported and lower
    (friction steals force at this amplitude)."""
    from thor_drake.actuation import sea, sea_diagrams

    off = mut_closed(sea, sea_diagrams, False)
    on = mut_closed(sea, sea_diagrams, True)
    print("chirp sysid closed loop: friction off", off, "on", on)
    assert off["bandwidth_hz"] == pytest.approx(42.07, rel=0.10)
    assert on["bandwidth_hz"] < off["bandwidth_hz"]


def mut_closed(sea, sea_diagrams, friction):
    r = sea_diagrams.sysid_closed_loop(
        sea.SeaConfig(num_actuators=1, friction_enabled=friction),
        duration=20.0)
    return {k: v for k, v in r.items() if not isinstance(v, np.ndarray)}
