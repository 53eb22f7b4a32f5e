"""Frequency response of Drake systems via linearization.

``linearize`` turns a discrete (or continuous) Drake system at an operating
point into state-space matrices.  For a system with a single discrete state
group (any LeafSystem, or a Diagram with one discrete leaf) it calls Drake's
own ``Linearize``.  Drake's ``Linearize`` aborts the process (a DRAKE_DEMAND,
not catchable) on a Diagram with several discrete state groups, even when
they share one period -- e.g. SeaBank + SeaForceController.  For those we do
the same computation Drake does: convert the whole diagram to AutoDiffXd,
seed the state and the chosen input with unit derivatives and read [A B] off
the unique periodic discrete update and [C D] off the output port.
``tests/test_frequency.py`` checks that both routes agree exactly.

Then: ``frequency_response`` (magnitude/phase with scipy.signal),
``bandwidth_hz`` (-3 dB), ``resonant_peak``, ``margins`` (gain/phase
margins of an open loop) and ``save_bode``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.systems.framework import InputPortIndex, OutputPortIndex
from pydrake.systems.primitives import Linearize

from thor_drake.errors import ThorInputError


@dataclass
class LinearModel:
    """x[k+1] = A x + B u, y = C x + D u (time_period > 0), or continuous
    (time_period == 0)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    time_period: float

    def dlti(self, output=0, input=0):
        """SISO scipy (d)lti for one output row / input column."""
        args = (self.A, self.B[:, input:input + 1],
                self.C[output:output + 1], self.D[output:output + 1,
                                                  input:input + 1])
        if self.time_period > 0:
            return scipy.signal.dlti(*args, dt=self.time_period)
        return scipy.signal.lti(*args)


def _port_index(system, port, kind):
    if port is None:
        return None
    if isinstance(port, int):
        return port
    if isinstance(port, str):
        get = (system.GetInputPort if kind == "input"
               else system.GetOutputPort)
        try:
            return get(port).get_index()
        except RuntimeError:
            raise ThorInputError(
                f"{system.get_name()} has no {kind} port {port!r}") from None
    return port.get_index()


def linearize(system, context, input_port, output_port,
              equilibrium_check_tolerance=1e-6) -> LinearModel:
    """Linearizes ``system`` at ``context`` from one input to one output port.

    Other input ports must be fixed in ``context`` (they are held at their
    values).  The operating point must be an equilibrium within the
    tolerance (np.inf to skip the check).

    Raises:
        ThorInputError: not at equilibrium, or no unique discrete period.
    """
    iu = _port_index(system, input_port, "input")
    iy = _port_index(system, output_port, "output")
    groups = context.num_discrete_state_groups()
    if context.has_only_continuous_state() or context.is_stateless() or (
            groups == 1 and context.num_continuous_states() == 0
            and context.num_abstract_states() == 0):
        try:
            lin = Linearize(system, context,
                            input_port_index=InputPortIndex(iu),
                            output_port_index=OutputPortIndex(iy),
                            equilibrium_check_tolerance=(
                                equilibrium_check_tolerance))
        except RuntimeError as e:
            raise ThorInputError(f"Linearize failed: {e}") from None
        return LinearModel(lin.A(), lin.B(), lin.C(), lin.D(),
                           lin.time_period())
    return _linearize_multi_group(system, context, iu, iy,
                                  equilibrium_check_tolerance)


def _linearize_multi_group(system, context, iu, iy, tol) -> LinearModel:
    if context.num_continuous_states() or context.num_abstract_states():
        raise ThorInputError(
            "linearize: mixed continuous/discrete or abstract state is not "
            "supported")
    attr = system.GetUniquePeriodicDiscreteUpdateAttribute()
    if attr is None:
        raise ThorInputError(
            "linearize: the discrete updates do not share one period")
    ad_sys = system.ToAutoDiffXd()
    ad_ctx = ad_sys.CreateDefaultContext()
    ad_ctx.SetTimeStateAndParametersFrom(context)
    groups = context.num_discrete_state_groups()
    x0 = [context.get_discrete_state(g).CopyToVector() for g in range(groups)]
    sizes = [x.size for x in x0]
    nx = sum(sizes)
    u_port = system.get_input_port(iu)
    nu = u_port.size()
    nz = nx + nu
    k = 0
    for g in range(groups):
        vals = [AutoDiffXd(x0[g][j], np.eye(nz)[k + j])
                for j in range(sizes[g])]
        ad_ctx.SetDiscreteState(g, np.array(vals, dtype=object))
        k += sizes[g]
    for p in range(system.num_input_ports()):
        port = system.get_input_port(p)
        if p == iu:
            if not port.HasValue(context):
                raise ThorInputError(
                    f"linearize: input port {port.get_name()} is not fixed")
            u0 = port.Eval(context)
            vals = [AutoDiffXd(u0[j], np.eye(nz)[nx + j]) for j in range(nu)]
            ad_sys.get_input_port(p).FixValue(
                ad_ctx, np.array(vals, dtype=object))
        elif port.HasValue(context):
            v = np.asarray(port.Eval(context), dtype=float)
            ad_sys.get_input_port(p).FixValue(
                ad_ctx, np.array([AutoDiffXd(x) for x in v], dtype=object))
    upd = ad_sys.EvalUniquePeriodicDiscreteUpdate(ad_ctx)
    rows = []
    xn = []
    for g in range(groups):
        vec = upd.get_vector(g).CopyToVector()
        xn.append(ExtractValue(vec).ravel())
        rows.append(_grad(vec, nz))
    AB = np.vstack(rows)
    y = ad_sys.get_output_port(iy).Eval(ad_ctx)
    CD = _grad(y, nz)
    dx = np.concatenate(xn) - np.concatenate(x0)
    if np.any(np.abs(dx) > tol):
        raise ThorInputError(
            f"linearize: not an equilibrium (max |x[k+1]-x[k]| = "
            f"{np.max(np.abs(dx)):.3g} > {tol:g})")
    return LinearModel(AB[:, :nx], AB[:, nx:], CD[:, :nx], CD[:, nx:],
                       attr.period_sec())


def _grad(vec, nz):
    g = ExtractGradient(np.asarray(vec, dtype=object))
    if g.shape[1] == 0:
        return np.zeros((len(vec), nz))
    return g


# --------------------------------------------------------------------------
# Frequency-domain figures.

def frequency_response(model, f_hz, output=0, input=0):
    """Complex response H(j 2 pi f) of a LinearModel (or a callable)."""
    f_hz = np.asarray(f_hz, dtype=float)
    if callable(model) and not isinstance(model, LinearModel):
        return np.asarray(model(f_hz))
    if isinstance(model, LinearModel):
        A, B = model.A, model.B[:, input:input + 1]
        C, D = model.C[output:output + 1], model.D[output:output + 1,
                                                   input:input + 1]
        if model.time_period > 0:
            z = np.exp(1j * 2 * math.pi * f_hz * model.time_period)
        else:
            z = 1j * 2 * math.pi * f_hz
        n = A.shape[0]
        out = np.empty(f_hz.shape, dtype=complex)
        eye = np.eye(n)
        for k, zk in enumerate(z.ravel()):
            out.ravel()[k] = (C @ np.linalg.solve(zk * eye - A, B)
                              + D)[0, 0] if n else D[0, 0]
        return out
    raise ThorInputError("frequency_response needs a LinearModel")


def magnitude_db(h):
    return 20 * np.log10(np.maximum(np.abs(h), 1e-300))


HALF_POWER_DB = 10 * math.log10(2.0)  # the "-3 dB" point, 3.0103 dB


def bandwidth_hz(f_hz, h, reference=None):
    """First frequency where |H| drops to half power (-3.01 dB) below
    ``reference`` (default |H| at the lowest frequency), linearly
    interpolated in dB; nan if never.
    """
    m = magnitude_db(h)
    ref = m[0] if reference is None else 20 * np.log10(abs(reference))
    below = np.nonzero(m < ref - HALF_POWER_DB)[0]
    if below.size == 0:
        return float("nan")
    k = below[0]
    if k == 0:
        return float(f_hz[0])
    f0, f1, m0, m1 = f_hz[k - 1], f_hz[k], m[k - 1], m[k]
    t = (ref - HALF_POWER_DB - m0) / (m1 - m0)
    return float(f0 + t * (f1 - f0))


def resonant_peak(f_hz, h, reference=None):
    """(peak dB above the low-frequency gain, frequency Hz)."""
    m = magnitude_db(h)
    ref = m[0] if reference is None else 20 * np.log10(abs(reference))
    k = int(np.argmax(m))
    return float(m[k] - ref), float(f_hz[k])


def margins(f_hz, loop):
    """Gain margin [dB], phase margin [deg] and crossovers of an open-loop
    response L (negative feedback, 1 + L).  nan where no crossing."""
    f_hz = np.asarray(f_hz)
    mag = np.abs(loop)
    ph = np.unwrap(np.angle(loop))
    pm, fc = float("nan"), float("nan")
    cross = np.nonzero((mag[:-1] >= 1) & (mag[1:] < 1))[0]
    if cross.size:
        k = cross[0]
        t = (0 - np.log(mag[k])) / (np.log(mag[k + 1]) - np.log(mag[k]))
        fc = float(f_hz[k] + t * (f_hz[k + 1] - f_hz[k]))
        phc = ph[k] + t * (ph[k + 1] - ph[k])
        pm = float(np.degrees(phc) + 180.0)
        pm = (pm + 180.0) % 360.0 - 180.0
    gm, fg = float("nan"), float("nan")
    # phase crossover: phase passes through -180 deg (mod 360)
    wrapped = (np.degrees(ph) + 180.0) % 360.0 - 180.0
    idx = np.nonzero(np.abs(np.diff(np.sign(wrapped))) > 0)[0]
    for k in idx:
        if abs(wrapped[k]) > 90:  # a wrap at +-180, i.e. the -180 crossing
            fg = float(f_hz[k])
            gm = float(-20 * np.log10(mag[k]))
            break
    return {"gain_margin_db": gm, "phase_crossover_hz": fg,
            "phase_margin_deg": pm, "gain_crossover_hz": fc}


def summary(f_hz, h):
    """Dict of bandwidth_hz, peak_db, peak_hz, dc_gain for a closed loop."""
    peak, fpk = resonant_peak(f_hz, h)
    return {"bandwidth_hz": bandwidth_hz(f_hz, h), "peak_db": peak,
            "peak_hz": fpk, "dc_gain": float(np.abs(h[0]))}


def bode_figure(f_hz, curves, title=""):
    """Matplotlib Bode figure.  ``curves``: list of (label, H, style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for item in curves:
        label, h = item[0], item[1]
        style = item[2] if len(item) > 2 else "-"
        fh = item[3] if len(item) > 3 else f_hz
        ax1.semilogx(fh, magnitude_db(h), style, label=label)
        ax2.semilogx(fh, np.degrees(np.unwrap(np.angle(h))), style,
                     label=label)
    ax1.set_ylabel("magnitude [dB]")
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("frequency [Hz]")
    ax1.grid(True, which="both", alpha=0.3)
    ax2.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    ax1.set_title(title)
    fig.tight_layout()
    return fig


def save_bode(path, f_hz, curves, title=""):
    """Writes a Bode PNG atomically (thor_drake.io)."""
    from thor_drake import io

    io.check_writable(path)
    fig = bode_figure(f_hz, curves, title)
    io.save_figure_atomic(fig, path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
