"""Swing-foot references and touchdown detection of the step behaviour.

Pure numpy; no Drake import.

Swing trajectory (:class:`SwingTrajectory`), from lift-off pose ``p0`` at
``t0`` to the foothold ``p1`` at the planned touchdown ``t1``:

* horizontal: a minimum-jerk quintic from ``p0`` to ``p1`` over the first
  ``xy_fraction`` of the swing, so the foot comes down vertically;
* vertical: a quintic up to the apex (``apex_m`` above the higher of the two
  footholds, zero velocity and acceleration there) at mid-swing, then a
  quintic down that reaches ``depth_m`` below ``p1`` with the descent speed
  ``touchdown_speed`` and zero acceleration at ``t1`` (so a foot that tracks
  it meets the ground just before ``t1`` and is pressed into it by then);
  after ``t1`` the reference keeps descending at that speed (a late
  touchdown) until it is ``late_limit_m`` below the foothold, where it
  stops;
* yaw: a minimum-jerk blend over the same horizontal window.

With ``lift_fraction`` > 0 the swing lifts first (for terrain with edges,
such as cinder blocks): a quintic straight up to the apex over the first
``lift_fraction`` of the swing, then the horizontal motion and yaw at the
apex height (minimum jerk, ending at ``xy_fraction``), then the quintic
descent onto the foothold over the rest.  The sole is at the apex height,
``apex_m`` above the higher foothold, whenever it moves horizontally, so it
clears every edge no higher than the higher foothold by ``apex_m``; while
it rises and descends it is straight above its lift-off pose or its
foothold.

Touchdown detection (:class:`TouchdownDetector`), from the swing sole's F/T
wrench as the bus delivers it, less its value in the air (the sole's own
weight below the sensor, about -6 N on THOR): contact when, after
``min_swing_fraction`` of the swing, the normal force exceeds
``force_low_n`` with the CoP inside the sole, or exceeds ``force_high_n``
alone, for ``filter_ticks`` consecutive controller ticks (a glitch
filter).  This is the rule of IHMC's
walking controller (a low threshold with a CoP check, a high one alone,
2-3 glitch ticks, contact ignored in the first half of the swing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from thor_drake.control.tasks import min_jerk


def _quintic(t, t0, t1, x0, v0, x1, v1):
    """Quintic Hermite on [t0, t1] with zero end accelerations; returns
    (x, v, a) at t (clamped to the interval)."""
    T = t1 - t0
    s = min(max((t - t0) / T, 0.0), 1.0)
    # Basis for x(s) with x(0)=x0, x'(0)=v0 T, x''(0)=0, x(1)=x1,
    # x'(1)=v1 T, x''(1)=0.
    s2, s3, s4, s5 = s * s, s ** 3, s ** 4, s ** 5
    h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h10 = s - 6 * s3 + 8 * s4 - 3 * s5
    h01 = 10 * s3 - 15 * s4 + 6 * s5
    h11 = -4 * s3 + 7 * s4 - 3 * s5
    d00 = -30 * s2 + 60 * s3 - 30 * s4
    d10 = 1 - 18 * s2 + 32 * s3 - 15 * s4
    d01 = 30 * s2 - 60 * s3 + 30 * s4
    d11 = -12 * s2 + 28 * s3 - 15 * s4
    a00 = -60 * s + 180 * s2 - 120 * s3
    a10 = -36 * s + 96 * s2 - 60 * s3
    a01 = 60 * s - 180 * s2 + 120 * s3
    a11 = -24 * s + 84 * s2 - 60 * s3
    x = h00 * x0 + h10 * v0 * T + h01 * x1 + h11 * v1 * T
    v = (d00 * x0 + d10 * v0 * T + d01 * x1 + d11 * v1 * T) / T
    a = (a00 * x0 + a10 * v0 * T + a01 * x1 + a11 * v1 * T) / (T * T)
    return x, v, a


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def late_limit_time(t1, touchdown_speed, late_limit_m, depth_m) -> float:
    """When a swing reference that is ``depth_m`` below its foothold at
    the planned touchdown ``t1`` and descends on at ``touchdown_speed``
    reaches ``late_limit_m`` below it (s); ``t1`` if it does not move."""
    if touchdown_speed <= 0:
        return t1
    return t1 + max(late_limit_m - depth_m, 0.0) / touchdown_speed


@dataclass(frozen=True)
class SwingTrajectory:
    """The swing-foot reference of one step (see the module docstring).

    Attributes:
        t0, t1: lift-off and planned touchdown times (s).
        p0, p1: lift-off and foothold positions of the sole frame (m).
        yaw0, yaw1: lift-off and foothold yaw (rad).
        apex_m: clearance of the apex above the higher foothold (m).
        touchdown_speed: descent speed at t1 and after (m/s).
        late_limit_m: how far below p1 the reference may descend (m).
        xy_fraction: fraction of the swing over which x, y and yaw move.
        depth_m: the descent aims this far below the foothold at t1, so
            that the foot meets the ground shortly before t1 and is pressed
            into it by t1 (m).
        lift_fraction: 0: the horizontal and vertical motions overlap (the
            apex at mid-swing); > 0: the foot rises straight up to the apex
            over this first fraction of the swing, moves horizontally at
            the apex height until ``xy_fraction``, then descends (must be
            below ``xy_fraction``).
    """
    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray
    yaw0: float
    yaw1: float
    apex_m: float
    touchdown_speed: float
    late_limit_m: float
    xy_fraction: float = 0.8
    depth_m: float = 0.0
    lift_fraction: float = 0.0

    def __post_init__(self):
        if not 0.0 <= self.lift_fraction < self.xy_fraction:
            raise ValueError(f"lift_fraction {self.lift_fraction} must be "
                             f"in [0, xy_fraction = {self.xy_fraction})")

    @property
    def apex_z(self) -> float:
        return max(self.p0[2], self.p1[2]) + self.apex_m

    @property
    def t_limit(self) -> float:
        """When the late descent reaches ``late_limit_m`` (s)."""
        return late_limit_time(self.t1, self.touchdown_speed,
                               self.late_limit_m, self.depth_m)

    def __call__(self, t: float):
        """(p, v, a, yaw, yaw_rate, yaw_acc) at time t."""
        t0, t1 = self.t0, self.t1
        t_xy = t0 + self.xy_fraction * (t1 - t0)
        if self.lift_fraction > 0.0:
            # Lift, move at the apex height, descend.
            t_up = t0 + self.lift_fraction * (t1 - t0)
            t_dn = t_xy
        else:
            # The apex at mid-swing, the horizontal motion from lift-off.
            t_up = t_dn = 0.5 * (t0 + t1)
        t_h0 = t_up if self.lift_fraction > 0.0 else t0
        p, v, a = (np.asarray(x, float).copy() for x in min_jerk(
            t, t_h0, t_xy, self.p0, self.p1))
        vd = self.touchdown_speed
        if t <= t_up:
            z, zd, zdd = _quintic(t, t0, t_up, self.p0[2], 0.0, self.apex_z,
                                  0.0)
        elif t <= t_dn:
            z, zd, zdd = self.apex_z, 0.0, 0.0
        elif t <= t1:
            z, zd, zdd = _quintic(t, t_dn, t1, self.apex_z, 0.0,
                                  self.p1[2] - self.depth_m, -vd)
        else:
            drop = min(self.depth_m + vd * (t - t1), self.late_limit_m)
            z = self.p1[2] - drop
            zd = -vd if drop < self.late_limit_m else 0.0
            zdd = 0.0
        p[2], v[2], a[2] = z, zd, zdd
        dyaw = _wrap(self.yaw1 - self.yaw0)
        y, yd, ydd = min_jerk(t, t_h0, t_xy, np.array([self.yaw0]),
                              np.array([self.yaw0 + dyaw]))
        return p, v, a, float(y[0]), float(yd[0]), float(ydd[0])


def cop_in_sole(wrench, depth: float):
    """CoP (x, y) in the sole frame at the sole bottom, ``depth`` below the
    F/T sensor, from the measured [torque; force] at the sensor; None when
    the normal force is not positive."""
    tx, ty, _, fx, fy, fz = (float(w) for w in wrench)
    if not fz > 0.0:
        return None
    return np.array([(-ty - depth * fx) / fz, (tx - depth * fy) / fz])


@dataclass
class TouchdownDetector:
    """Touchdown from the swing sole's F/T wrench (module docstring).

    Attributes:
        force_low_n: normal force above which contact counts if the CoP is
            inside the sole (N).
        force_high_n: normal force above which contact counts alone (N).
        filter_ticks: consecutive ticks the condition must hold.
        min_swing_fraction: contact is ignored before this fraction of the
            planned swing.
        sole_x, sole_y: the sole rectangle (x range, half width) in the
            sole frame (m), for the CoP check.
        depth: sole bottom below the F/T sensor (m).
    """
    force_low_n: float
    force_high_n: float
    filter_ticks: int
    min_swing_fraction: float
    sole_x: tuple
    sole_y: float
    depth: float

    def contact(self, wrench, baseline=None, low_n=None) -> bool:
        """The per-tick contact condition (before the glitch filter), on
        the wrench less ``baseline`` (the swing sole's own load on the
        sensor: the mass below it, measured in the air).  ``low_n``: a
        low threshold above ``force_low_n`` (the high one is then at
        least as high)."""
        if not np.all(np.isfinite(wrench)):
            return False
        if baseline is not None:
            wrench = np.asarray(wrench, float) - baseline
        low, high = self.force_low_n, self.force_high_n
        if low_n is not None and low_n > low:
            low, high = low_n, max(high, low_n)
        fz = float(wrench[5])
        if fz > high:
            return True
        if fz > low:
            cop = cop_in_sole(wrench, self.depth)
            return (cop is not None
                    and self.sole_x[0] <= cop[0] <= self.sole_x[1]
                    and abs(cop[1]) <= self.sole_y)
        return False

    def step(self, count: int, wrench, swing_fraction: float,
             baseline=None, low_n=None):
        """One tick: returns (new count, touchdown detected)."""
        if swing_fraction < self.min_swing_fraction:
            return 0, False
        count = count + 1 if self.contact(wrench, baseline, low_n) else 0
        return count, count >= self.filter_ticks
