"""Experimental system identification as in Sec. 2.4.1.

Excitation: a sinusoidal chirp plus band-limited (150 Hz) white noise; the
response is sampled (400 Hz on THOR), the FRF is the H1 estimate
H = S_yu / S_uu (scipy.signal.csd / welch), and a second-order model
K wn^2 / (s^2 + 2 zeta wn s + wn^2) is fitted to it (eq. 2.16), giving
omega_n, zeta and the D.C. gain.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize
import scipy.signal

from thor_drake.errors import ThorInputError


def excitation(duration, rate_hz, chirp_amplitude, noise_rms, f0=0.2,
               f1=60.0, noise_band_hz=150.0, seed=0, offset=0.0):
    """Chirp (logarithmic f0 -> f1 over ``duration``) plus white noise
    low-passed at ``noise_band_hz`` (8th-order Butterworth, zero-phase).

    Returns (t, u) sampled at ``rate_hz``.  Deterministic given ``seed``.
    """
    if not (duration > 0 and rate_hz > 0):
        raise ThorInputError("excitation needs duration > 0 and rate_hz > 0")
    if not noise_band_hz < rate_hz / 2:
        raise ThorInputError("noise_band_hz must be below Nyquist")
    n = int(round(duration * rate_hz))
    t = np.arange(n) / rate_hz
    u = chirp_amplitude * scipy.signal.chirp(t, f0=f0, t1=duration, f1=f1,
                                             method="logarithmic", phi=-90)
    if noise_rms > 0:
        rng = np.random.default_rng(seed)
        w = rng.standard_normal(n + 2000)
        sos = scipy.signal.butter(8, noise_band_hz, fs=rate_hz,
                                  output="sos")
        w = scipy.signal.sosfiltfilt(sos, w)[1000:1000 + n]
        u = u + noise_rms * w / np.std(w)
    return t, u + offset


def h1_estimate(u, y, fs, nperseg=1024, detrend="constant"):
    """H1 = S_yu / S_uu with coherence.  Returns (f, H, coherence)."""
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.shape != y.shape or u.ndim != 1:
        raise ThorInputError("h1_estimate needs equal-length 1-D signals")
    nperseg = min(nperseg, u.size)
    f, suu = scipy.signal.welch(u, fs=fs, nperseg=nperseg, detrend=detrend)
    _, syu = scipy.signal.csd(u, y, fs=fs, nperseg=nperseg, detrend=detrend)
    _, coh = scipy.signal.coherence(u, y, fs=fs, nperseg=nperseg,
                                    detrend=detrend)
    # scipy.signal.csd(x, y) = conj(X) Y -> S_xy; with x = u it is S_uy in
    # scipy's naming, i.e. E[U* Y] = the cross-spectrum S_yu of the text.
    return f, syu / suu, coh


def second_order(f_hz, dc_gain, omega_n_hz, zeta):
    s = 1j * 2 * math.pi * np.asarray(f_hz, float)
    wn = 2 * math.pi * omega_n_hz
    return dc_gain * wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)


def fit_second_order(f_hz, H, fmin=0.5, fmax=40.0, coherence=None,
                     min_coherence=0.5, delay=0.0):
    """Least-squares fit of eq. 2.16 (times the D.C. gain) to FRF data.

    Residuals are relative complex errors (H_model - H)/|H| on fmin..fmax
    where the coherence exceeds ``min_coherence``; ``delay`` [s] is a known
    pure delay folded into the model (e.g. half a sample of ZOH).

    Returns dict with ``omega_n_hz``, ``zeta``, ``dc_gain`` and ``rms_rel``.
    """
    f_hz = np.asarray(f_hz)
    H = np.asarray(H)
    sel = (f_hz >= fmin) & (f_hz <= fmax)
    if coherence is not None:
        sel &= np.asarray(coherence) >= min_coherence
    if np.count_nonzero(sel) < 6:
        raise ThorInputError("fit_second_order: too few usable frequencies")
    fs, Hs = f_hz[sel], H[sel]
    dly = np.exp(-1j * 2 * math.pi * fs * delay)
    # initial guess: D.C. gain from the lowest bins, peak of |H| for wn
    k0 = abs(Hs[:3]).mean()
    wn0 = fs[np.argmax(abs(Hs))]
    z0 = max(0.05, min(1.0, k0 / (2 * abs(Hs).max())))

    def res(p):
        m = second_order(fs, p[0], p[1], p[2]) * dly
        r = (m - Hs) / np.abs(Hs)
        return np.concatenate([r.real, r.imag])

    sol = scipy.optimize.least_squares(
        res, [k0, wn0, z0], bounds=([0, 0.01, 1e-4], [np.inf, 1e3, 10]))
    k, wn, z = sol.x
    rms = float(np.sqrt(np.mean(res(sol.x) ** 2)))
    return {"dc_gain": float(k), "omega_n_hz": float(wn), "zeta": float(z),
            "rms_rel": rms}


def closed_loop_figures(f_hz, H, fmin=None, fmax=None, smooth_bins=3):
    """-3 dB bandwidth and resonant peak of an estimated closed-loop FRF.

    The reference level is the mean |H| of the first few bins above
    ``fmin``; only bins up to ``fmax`` are searched; |H| is smoothed over
    ``smooth_bins`` bins (moving average in dB) against the variance of the
    estimate.
    """
    from thor_drake.analysis import frequency

    f_hz = np.asarray(f_hz)
    sel = f_hz > (fmin if fmin is not None else f_hz[1])
    if fmax is not None:
        sel &= f_hz <= fmax
    f, h = f_hz[sel], np.asarray(H)[sel]
    m = 20 * np.log10(np.abs(h))
    if smooth_bins > 1:
        ker = np.ones(smooth_bins) / smooth_bins
        m = np.convolve(np.pad(m, smooth_bins // 2, mode="edge"), ker,
                        mode="valid")[:m.size]
    ref = float(np.mean(m[:3]))
    hs = 10 ** (m / 20)
    bw = frequency.bandwidth_hz(f, hs, reference=10 ** (ref / 20))
    k = int(np.argmax(m))
    return {"bandwidth_hz": bw, "peak_db": float(m[k] - ref),
            "peak_hz": float(f[k]), "dc_gain": float(10 ** (ref / 20))}
