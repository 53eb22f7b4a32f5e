"""Controller-model error: the controller's link parameters set apart from
the plant's by seeded random fractions.

THOR's controller computes its dynamics terms from a rigid-body model of
the robot (Sec. 3.4); on the hardware that model's masses, inertias and
centres of mass are estimates (the Sec. 3.7 integral gains are there for
such steady-state model errors).  In simulation the controller model is
built from the same model file as the plant, so it is exact unless
``controller.model_error`` says otherwise: per link with mass > 0, in body
index order, four draws from numpy's ``default_rng(seed)``:

- the mass is scaled by (1 + u_m), u_m uniform in
  [-``mass_fraction``, +``mass_fraction``];
- the rotational inertia about the link's centre of mass by (1 + u_I),
  its own draw in [-``inertia_fraction``, +``inertia_fraction``];
- the centre of mass moves by a vector uniform in the ball of radius
  ``com_offset_m`` (a normal direction, a radius ``com_offset_m``
  times the cube root of a uniform draw).

Every link draws its numbers whatever the fractions (they only scale the
draws), so one seed gives the same pattern of errors at every size, and
a sweep over ``mass_fraction`` compares like with like.  The plant keeps
its own parameters; the controller's are context parameters of its model
(:meth:`thor_drake.control.wbc.ControllerModel.new_context`).
"""

import dataclasses as dc
import math

import numpy as np

from thor_drake.errors import ThorInputError

#: The fractions must be below this: a link at half (or double) its mass
#: is no longer a model "error".
MAX_FRACTION = 0.5
#: The largest CoM offset (m): THOR's largest links (the torso box, the
#: thighs) span some 0.3-0.4 m.
MAX_COM_OFFSET_M = 0.1


@dc.dataclass
class ModelError:
    """How far the controller's model is from the plant: per link with
    mass > 0, in body index order, seeded draws scale its mass and its
    rotational inertia and move its centre of mass
    (``thor_drake/control/model_error.py``).

    Attributes:
        mass_fraction: each link's mass is scaled by (1 + u), u uniform in
            [-mass_fraction, +mass_fraction]; in [0, 0.5).  0 (the
            default): the plant's masses.
        inertia_fraction: each link's rotational inertia about its centre
            of mass is scaled by (1 + u), its own draw in
            [-inertia_fraction, +inertia_fraction]; in [0, 0.5).  0 (the
            default): the plant's inertias.
        com_offset_m: each link's centre of mass moves by a random vector
            of length at most this (uniform in the ball) (m); in [0, 0.1].
            0 (the default): the plant's centres of mass.
        seed: seed of the draws (numpy's default generator), in
            [0, 2^32 - 1].  All three at 0: the controller model is the
            plant's, and the run is bit-identical to one without the block.
    """
    mass_fraction: float = 0.0
    inertia_fraction: float = 0.0
    com_offset_m: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        """Any parameter changed."""
        return bool(self.mass_fraction or self.inertia_fraction
                    or self.com_offset_m)


def validate_model_error(e: ModelError,
                         prefix: str = "controller.model_error") -> None:
    """ThorInputError naming the ``prefix.`` key."""
    from thor_drake.schema import check_seed, short

    for key in ("mass_fraction", "inertia_fraction"):
        v = getattr(e, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or \
                not (math.isfinite(v) and 0.0 <= v < MAX_FRACTION):
            raise ThorInputError(f"{prefix}.{key} must be a number in "
                                 f"[0, {MAX_FRACTION:g}), got {short(v)}")
    v = e.com_offset_m
    if isinstance(v, bool) or not isinstance(v, (int, float)) or \
            not (math.isfinite(v) and 0.0 <= v <= MAX_COM_OFFSET_M):
        raise ThorInputError(f"{prefix}.com_offset_m must be a number in "
                             f"[0, {MAX_COM_OFFSET_M:g}] m, got {short(v)}")
    check_seed(f"{prefix}.seed", e.seed)


@dc.dataclass(frozen=True)
class LinkError:
    """One link's parameters in the controller model.

    Attributes:
        body: the body's name.
        mass_scale: its mass over the plant's.
        inertia_scale: its central rotational inertia over the plant's.
        com_offset_m: its centre of mass minus the plant's, body frame (m).
    """
    body: str
    mass_scale: float
    inertia_scale: float
    com_offset_m: tuple


def draw_link_errors(e: ModelError, bodies) -> list:
    """:class:`LinkError` per body of ``bodies`` with default mass > 0, in
    the given order (the draws of the module docstring)."""
    rng = np.random.default_rng(e.seed)
    out = []
    for body in bodies:
        if not body.default_mass() > 0:
            continue
        u_m, u_i = rng.uniform(-1.0, 1.0, 2)
        d = rng.standard_normal(3)
        r = e.com_offset_m * float(rng.uniform()) ** (1.0 / 3.0)
        n = float(np.linalg.norm(d))
        offset = d * (r / n) if n > 0 else np.zeros(3)
        out.append(LinkError(
            body=body.name(), mass_scale=1.0 + e.mass_fraction * float(u_m),
            inertia_scale=1.0 + e.inertia_fraction * float(u_i),
            com_offset_m=tuple(float(x) for x in offset)))
    return out


def spatial_inertia(body, err: LinkError):
    """``body``'s spatial inertia about its origin, in its frame
    (``M_BBo_B``), with ``err`` applied to its default one."""
    from pydrake.multibody.tree import SpatialInertia

    M = body.default_spatial_inertia()
    p = np.asarray(M.get_com(), float)
    I_cm = M.Shift(p).CalcRotationalInertia()
    return SpatialInertia.MakeFromCentralInertia(
        M.get_mass() * err.mass_scale, p + np.asarray(err.com_offset_m),
        I_cm * err.inertia_scale)
