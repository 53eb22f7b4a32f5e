"""Terrain library: the grounds THOR stands and walks on in simulation.

One plain dataclass per terrain kind (loadable from YAML with
``pydrake.common.yaml.yaml_load_typed`` as the tagged union
:data:`TerrainConfig`, e.g. ``terrain: !Grass {point_stiffness: 2.0e+4}``),
:func:`validate_terrain` to check a config, and :func:`add_terrain` to
register the terrain's collision and visual geometry with a
``MultibodyPlant`` before ``Finalize()``.

Contact model
    The plant is expected to run discrete SAP (time_step 1e-3) with
    ``contact_model="point"``; THOR's feet are 4 radius-0.01 m spheres per
    sole.  Every terrain therefore expresses its compliance with
    point-contact material properties, registered fresh on each geometry:

    - ``point_stiffness`` k [N/m], *per contact point*.  With 8 foot
      spheres in double support a 60 kg robot sinks m g / (8 k).
    - ``relaxation_time`` tau [s]: the linear Kelvin-Voigt dissipation used
      by ``discrete_contact_approximation="sap"`` (fn = k (x + tau xdot)).
    - ``hunt_crossley_dissipation`` d [s/m]: used instead of tau by the
      "lagged" and "similar" approximations (fn = k x (1 + d xdot)).
    - ``friction``: Coulomb coefficient, static = dynamic (SAP uses only the
      dynamic one).

    Drake combines the two geometries of a contact pair (foot sphere and
    terrain) as: k = k_f k_t / (k_f + k_t) (springs in series),
    tau = tau_f + tau_t (a geometry without tau counts as 0.1 s!),
    d = (k_t d_f + k_f d_t) / (k_f + k_t), mu = 2 mu_f mu_t / (mu_f + mu_t).
    So the configured values are the *terrain material's*, and equal the
    pair's only when the foot is much stiffer, has tau = 0 and the same
    friction.  Pass ``foot=FootMaterial(...)`` to :func:`add_terrain` and
    the terrain's material is solved so that the *pair* (foot, terrain) has
    exactly the configured values.

Geometry
    All fixed terrain geometry is registered on the world body (anchored in
    SceneGraph, so it costs nothing per time step), with names prefixed
    ``terrain_``; contact results thus name the body ``world`` for any
    ground contact.  (Geometry on a body *welded* to the world is not
    anchored: with 1600 gravel stones that made registration quadratic,
    10 s, and each step 20x slower.)  The balance board is the
    separate body ``balance_board`` on the revolute joint
    ``balance_board_hinge`` (parent: world).  HalfSpaces are not drawn in
    Meshcat, so each ground also gets a thin visual box whose top face is
    the ground surface.

Randomness
    Gravel is the only random terrain.  Its layout is a pure function of
    ``random_seed`` (numpy ``default_rng``): it is model structure, fixed
    before Finalize, not context state.
"""


import dataclasses
import functools
import math
import typing
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from thor_drake.errors import ThorInputError

#: Name of the model instance holding the terrain's moving bodies.
TERRAIN_MODEL_INSTANCE = "terrain"
#: Prefix of every terrain geometry name (all on the world body).
GEOMETRY_PREFIX = "terrain_"
#: Balance board body and hinge joint names.
BALANCE_BOARD_BODY = "balance_board"
BALANCE_BOARD_JOINT = "balance_board_hinge"
#: Half-extent [m] of the thin visual box drawn for a HalfSpace ground.
GROUND_VISUAL_HALF_EXTENT = 10.0
#: Thickness [m] of that visual box (its top face is the ground surface).
GROUND_VISUAL_THICKNESS = 0.02
#: Size [m] of the box ground of terrains with fixed geometry (Gravel,
#: CinderBlocks, Steps, and any terrain with a plate, a pit or fixed debris;
#: cut into cells around each pit); the other grounds are HalfSpaces.
GROUND_BOX_SIZE = (20.0, 20.0, 1.0)


# --------------------------------------------------------------------------
# Features: composable with every terrain (``features: [!Plate {...}]``).
# --------------------------------------------------------------------------

@dataclass
class Plate:
    """A raised stiff plate lying on the ground (an obstacle off the plan).

    A box whose footprint is ``size_xy`` about ``center_xy``, rotated by
    ``yaw_deg``, with its top ``height`` above the base ground (on Slope:
    above the deck, along its normal).  It is fixed, rigid-hydroelastic
    with hydroelastic contact, and carries the terrain's point material.

    Args:
        center_xy: Footprint centre [m], world x, y.
        size_xy: Footprint [m] along the plate's own x, y (0.4 x 0.3: a
            0.25 x 0.14 m sole lands fully on it with room for a few cm of
            placement error).
        height: Top above the base ground [m] (0.03: the 3 cm unexpected
            obstacle of a touchdown test; > 0).
        yaw_deg: Rotation about world z [deg].
    """

    center_xy: list[float] = field(default_factory=lambda: [0.5, 0.0])
    size_xy: list[float] = field(default_factory=lambda: [0.4, 0.3])
    height: float = 0.03
    yaw_deg: float = 0.0


@dataclass
class Pit:
    """A rectangular hole in a flat ground, aligned with world x, y.

    The ground is built as stiff boxes around the hole plus a pit floor
    ``depth`` below the base ground.  Possible on Cement, Gravel,
    CinderBlocks, Steps and (point contact only) Grass; Slope and
    BalanceBoard raise ThorInputError.  Where pits overlap, the shallower
    floor is the surface.

    Args:
        center_xy: Hole centre [m], world x, y.
        size_xy: Hole size [m] along world x, y (0.4 x 0.3: a sole lands
            fully inside it).  The hole must lie within the 20 x 20 m
            ground.
        depth: Floor below the base ground [m] (0.03: the 3 cm unexpected
            step down of a touchdown test; > 0, <= 0.5).
    """

    center_xy: list[float] = field(default_factory=lambda: [0.5, 0.0])
    size_xy: list[float] = field(default_factory=lambda: [0.4, 0.3])
    depth: float = 0.03


@dataclass
class Debris:
    """A few small boards or stones scattered on the path (Fig. 3.13).

    ``count`` pieces lie flat, at seeded positions and yaws inside the
    region ``center_xy`` +- ``size_xy`` / 2, not overlapping each other,
    on the surface below them.  They are absent from any plan and from
    ``height_at``.  Boards are boxes; free stones are ellipsoids (as in
    :class:`LooseStones`), fixed ones boxes.  Fixed pieces are stiff
    geometry on the world; free pieces are bodies ``terrain_debris_NN`` of
    the ``terrain`` model instance, with the contact material of
    :class:`LooseStones`' defaults (under point contact a free board rests
    on four 2 mm spheres under its corners, since a box on a plane gets
    one rocking contact point).  On BalanceBoard, keep fixed debris off
    the board: it does not move with it.

    Args:
        center_xy: Region centre [m], world x, y.
        size_xy: Region size [m] along world x, y (0.5 x 0.4: a step and
            both feet).
        count: Number of pieces [-] (3; >= 1).  Free pieces count towards
            ``MAX_FREE_PIECES``.
        shape: ``"board"`` (each piece ``board_size``) or ``"stone"``
            (each edge uniform in [``stone_size_min``, ``stone_size_max``],
            the smallest one vertical).
        free: False: fixed to the world; True: free bodies that slide and
            tip.
        board_size: Board edges [m] (0.2 x 0.09 x 0.02: an offcut of a
            2 x 4 in plank lying on its face).
        stone_size_min: Smallest stone edge [m] (0.02).
        stone_size_max: Largest stone edge [m] (0.05).
        density: Free pieces' density [kg/m^3] (600: softwood; use about
            2600 for stone).
    """

    center_xy: list[float] = field(default_factory=lambda: [0.5, 0.0])
    size_xy: list[float] = field(default_factory=lambda: [0.5, 0.4])
    count: int = 3
    shape: str = "board"
    free: bool = False
    board_size: list[float] = field(
        default_factory=lambda: [0.2, 0.09, 0.02])
    stone_size_min: float = 0.02
    stone_size_max: float = 0.05
    density: float = 600.0


@dataclass
class LooseStones:
    """Loose stones under the footholds of a walking path: gravel that
    shifts underfoot (Sec. 3.7.2).

    ``per_foothold`` stones (free bodies ``terrain_stone_NN`` of the
    ``terrain`` model instance) are ellipsoids whose diameters are three
    seeded edges, the smallest vertical; each rests on its bottom pole (a
    stable equilibrium) on the surface below it, at seeded positions
    within ``spread`` of each foothold and seeded yaws, not overlapping;
    so they are at rest before a foot lands.  Being round, a stone that a
    sole lands on off-centre rolls and tips, as gravel does (a flat box
    pressed between sole and ground stays put by friction).  With
    hydroelastic contact each stone is a stiff compliant-hydroelastic
    ellipsoid, so stone-ground, stone-sole and stone-stone contacts are
    pressure patches (rigid-vs-rigid would fall back to point contact);
    with point contact it touches through one smooth point per pair,
    which does not rock.  Fixed Gravel stones that would overlap a loose
    stone, a plate or a pit are left out.

    Args:
        footholds_xy: Sole centres [m], world [[x, y], ...] where stones
            go.  Empty (the default): the ``footholds`` given to
            :func:`add_terrain` (the station passes its walking plan's).
        per_foothold: Stones per foothold [-] (3: one or two end up under
            a 0.25 x 0.14 m sole).  The total counts towards
            ``MAX_FREE_PIECES``.
        spread: Radius [m] around each foothold within which a stone's
            centre lies (0.06: inside the sole's footprint).
        size_min: Smallest stone edge [m] (each of the 3 edges is uniform
            in [size_min, size_max]; 2-5 cm: coarse gravel).
        size_max: Largest stone edge [m].
        density: [kg/m^3] (2600: granite; a 3.5 cm stone is 0.11 kg).
        hydroelastic_modulus: Stone modulus [Pa] (5e8: its stiffness per
            area E / (h / 2) >= 2e10 Pa/m is 20x the sole pad's 1e9, so
            the stone barely deforms).
        friction: Coulomb coefficient [-] (stone on stone and rubber on
            stone, 0.6).
        rigid: With hydroelastic contact, make each stone
            rigid-hydroelastic instead of compliant [-] (default false).
            The sole pad, 1/20 as stiff, still meets a stone with a
            pressure patch, but stone-ground and stone-stone contacts
            become single points (rigid-vs-rigid falls back to point
            contact, with the point material): a round stone on flat
            ground touches at one point anyway.  A compliant stone's
            fine tetrahedral mesh against a box ground costs about 1 s
            of wall time per simulated second each (0.04 s rigid), so
            a walk over two dozen stones needs this (walk_gravel.yaml).
            No effect under point contact.
    """

    footholds_xy: list[list[float]] = field(default_factory=list)
    per_foothold: int = 3
    spread: float = 0.06
    size_min: float = 0.02
    size_max: float = 0.05
    density: float = 2600.0
    hydroelastic_modulus: float = 5.0e8
    friction: float = 0.6
    rigid: bool = False


#: The ``features`` list element: a tagged union (``!Plate {}``...).
FeatureConfig = typing.Union[Plate, Pit, Debris, LooseStones]
#: The concrete feature classes, in the union's order.
FEATURE_KINDS = typing.get_args(FeatureConfig)

# --------------------------------------------------------------------------
# Config dataclasses.
# --------------------------------------------------------------------------

@dataclass
class Cement:
    """Flat, stiff ground at z = 0 (the lab floor; Fig. 2.16, 3.8).

    Args:
        friction: Coulomb coefficient [-] (rubber sole on concrete, 0.8).
        point_stiffness: Per-contact-point stiffness [N/m].  1e7 gives
            m g / (8 k) = 7 um sinkage for 60 kg on 8 spheres: rigid for
            control purposes, yet soft enough for SAP to resolve without
            near-rigid regularisation at dt = 1e-3.
        relaxation_time: Kelvin-Voigt dissipation time [s] (SAP), 2e-3:
            about the critical value 2 / omega for omega = sqrt(8 k / m).
        hunt_crossley_dissipation: [s/m] (lagged/similar), 10: impacts at
            >= 0.15 m/s are essentially plastic (d v >= 1.5).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    friction: float = 0.8
    point_stiffness: float = 1.0e7
    relaxation_time: float = 2.0e-3
    hunt_crossley_dissipation: float = 10.0
    features: list[FeatureConfig] = field(default_factory=list)


@dataclass
class Grass:
    """Flat, compliant, lossy ground at z = 0 (unloaded surface; Fig. 3.8).

    Point contact: the ground is a HalfSpace whose point material
    (``point_stiffness``, 1e4 N/m per sphere) is the compliance.

    Hydroelastic contact: the ground is a distributed compliant layer, a
    20 x 20 m compliant-hydroelastic tetrahedral slab of thickness 2 t
    (t = ``layer_thickness``) whose top face is z = 0
    (:func:`grass_layer_vtk`).  Drake gives it a pressure rising linearly
    from 0 at its surface to E (``hydroelastic_modulus``) at depth t, so
    over the whole walking area (farther than t from the slab's edges) it
    is a Winkler foundation of stiffness per area k_g = E / t: p = k_g s at
    sinkage s.  The compliant sole pad (2 E_p / h_p = 1e9 Pa/m) touches it
    compliant-vs-compliant and acts in series, k = 1 / (1 / k_g + h_p /
    (2 E_p)), 0.06% below k_g.  A rigid sole then sinks s = p / k and has
    the tilt stiffness of a distributed ground, K = k b L^3 / 12 per sole
    about its y axis (b = 0.14, L = 0.25 m; 109 N m/rad by default;
    0.76-0.95 of it measured, see docs/terrain.md).  This is soft: two
    soles give 218 N m/rad in pitch, less than m g h = 530 N m/rad of
    THOR's CoM 0.9 m up, so a robot with stiff ankles tips over; sinkage
    beyond L^2 / (12 h) = 5.8 mm always does this, and balance needs the
    ankles.  Cost: building the layer takes about 2 s, and two resting
    soles on it 2.5 s of wall time per simulated second (0.55 s on rigid
    ground, 1.2 s on Drake's coarser compliant box, whose tilt stiffness
    fell to 0.65 of Winkler's).
    The point material stays for contacts without hydroelastic geometry.

    Args:
        friction: Coulomb coefficient [-] (shoe on dry turf, 0.6).
        point_stiffness: Per-contact-point stiffness [N/m].  1e4 sinks a
            60 kg robot by 7.4 mm in double support (8 spheres) and 14.7 mm
            in single support (4 spheres): the "deflects significantly under
            load" of Sec. 3.7.2 at centimetre scale.  The 2e4-5e4 range first
            suggested gives only 1.5-3.7 mm in double support.
        relaxation_time: [s] (SAP), 0.04: damping ratio about 0.7 for the
            60 kg double-support mode (zeta = tau sqrt(8 k / m) / 2).
        hunt_crossley_dissipation: [s/m] (lagged/similar), 5: the same
            damping ratio about 0.7 (linearised c = d m g).  Under
            hydroelastic contact the pair takes the grass's tau and,
            the grass being far softer, about its d: damping ratios 0.53
            (SAP) and 0.93 (lagged) for the double-support mode (pad and
            layer in series, 42 kN/m for 60 kg).
        hydroelastic_modulus: E [Pa] of the compliant layer (hydroelastic
            contact only), 6e4: with ``layer_thickness`` 0.1 m,
            k_g = 6e5 Pa/m, so THOR on two soles (588 N on 0.07 m^2,
            8.4 kPa) sinks 14 mm and on one sole 28 mm.  The dissertation
            gives no sinkage for THOR's grass, only that it "deflects
            significantly under load" (Sec. 3.7.2); 1-2 cm is the print a
            shoe leaves in lawn turf, whose thatch and root layer are the
            compliance (0.6 MN/m^3, well below the subgrade moduli of bare
            soils, several MN/m^3 for loose sand), and twice the point
            model's 7.4 mm.
        layer_thickness: t [m] (hydroelastic contact only), 0.1: the depth
            at which the layer's pressure reaches E; the box is 2 t thick.
            Only E / t sets the stiffness; t must exceed the deepest
            sinkage (a sole never reaches the medial surface).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    friction: float = 0.6
    point_stiffness: float = 1.0e4
    relaxation_time: float = 0.04
    hunt_crossley_dissipation: float = 5.0
    hydroelastic_modulus: float = 6.0e4
    layer_thickness: float = 0.1
    features: list[FeatureConfig] = field(default_factory=list)


@dataclass
class Gravel:
    """Randomly tilted small stones fixed on stiff ground (Fig. 3.8).

    Stones are boxes welded to the world, half-buried (centre at z = 0,
    or ``embed_depth`` below), so the surface is uneven at the scale of
    the foot spheres (loose stones that shift underfoot: the
    :class:`LooseStones` feature, on this or any terrain).  Outside the
    patch the ground is flat at z = 0.  The layout is drawn from
    ``random_seed`` given to :func:`add_terrain`.

    Args:
        center_xy: Patch centre [m] in world x, y.
        size_xy: Patch size [m] along world x, y (2 x 1 m: a stance plus a
            few steps).
        num_pieces: Number of stones [-].  800 gives a summed footprint of
            about half the default patch, so foot spheres land on stones,
            between stones and on stone edges alike.  Build cost grows
            quadratically (SceneGraph filters anchored pairs): about 1 s
            for 800 stones, 4 s for 1600; the per-step cost does not grow.
            At most ``MAX_GRAVEL_PIECES`` (3200).
        piece_size_min: Smallest stone edge [m] (each of the 3 edges is
            drawn uniformly in [min, max]).  2-5 cm: coarse gravel, the
            scale of a foot sphere (1 cm radius).
        piece_size_max: Largest stone edge [m]; at most
            ``MAX_GRAVEL_PIECE_SIZE_M`` (0.1 m).
        max_tilt_deg: Bound on each stone's tilt [deg] (angle between its
            z axis and world z), drawn uniformly in [0, bound] about a
            uniformly random horizontal axis; yaw is uniform.
        friction: Coulomb coefficient [-] (rubber on rock, 0.7).
        embed_depth: Depth [m] of the stone centres below the ground
            surface (0: half-buried, tops 1-3.5 cm above the ground).
            A deeper bed keeps the stone tops near the level of the
            ground around the patch, as gravel poured flush with a path
            (the tops keep their spread, so a sole still rests tilted on
            the highest few); at most ``piece_size_max / 2``.
        point_stiffness: [N/m] per contact point, stones and ground (stiff).
        relaxation_time: [s] (SAP).
        hunt_crossley_dissipation: [s/m] (lagged/similar).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    center_xy: list[float] = field(default_factory=lambda: [0.0, 0.0])
    size_xy: list[float] = field(default_factory=lambda: [2.0, 1.0])
    num_pieces: int = 800
    piece_size_min: float = 0.02
    piece_size_max: float = 0.05
    max_tilt_deg: float = 20.0
    friction: float = 0.7
    embed_depth: float = 0.0
    point_stiffness: float = 1.0e7
    relaxation_time: float = 2.0e-3
    hunt_crossley_dissipation: float = 10.0
    features: list[FeatureConfig] = field(default_factory=list)


@dataclass
class Block:
    """One cinder block (a box standing on the ground).

    Args:
        center_xy: Centre of the block's footprint [m], world x, y.
        size_xy: Footprint [m] along the block's own x, y (0.4 x 0.4: two
            0.39 x 0.19 m blocks side by side, room for a 0.25 x 0.14 foot).
        height: Height of the top surface above the ground [m] (> 0).
            0.075 and 0.15 m are the block heights of Fig. 4.7.
        yaw_deg: Rotation of the block about world z [deg].
    """

    center_xy: list[float] = field(default_factory=lambda: [0.5, 0.0])
    size_xy: list[float] = field(default_factory=lambda: [0.4, 0.4])
    height: float = 0.075
    yaw_deg: float = 0.0


def _default_blocks() -> list[Block]:
    return [Block(center_xy=[0.5, 0.1], height=0.075),
            Block(center_xy=[0.9, -0.1], height=0.15),
            Block(center_xy=[1.3, 0.1], height=0.075)]


@dataclass
class CinderBlocks:
    """Flat stiff ground with cinder blocks on it (Fig. 4.7).

    Blocks may overlap (they are all fixed geometry); the top surface at a
    point is the highest block there.

    Args:
        blocks: The blocks (default: 0.075, 0.15, 0.075 m tall, alternating
            +-0.1 m laterally, 0.4 m apart, as in Fig. 4.7).
        friction: Coulomb coefficient [-], blocks and ground (0.8).
        point_stiffness: [N/m] per contact point (concrete, stiff).
        relaxation_time: [s] (SAP).
        hunt_crossley_dissipation: [s/m] (lagged/similar).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    blocks: list[Block] = field(default_factory=_default_blocks)
    friction: float = 0.8
    point_stiffness: float = 1.0e7
    relaxation_time: float = 2.0e-3
    hunt_crossley_dissipation: float = 10.0
    features: list[FeatureConfig] = field(default_factory=list)


@dataclass
class Steps:
    """A staircase along world +x on flat stiff ground.

    Step i occupies x in [start_x + i tread_depth, start_x + (i+1)
    tread_depth], y in [center_y - width/2, center_y + width/2] and z in
    [0, heights[i]] (solid).  Heights are absolute, so a decreasing list
    gives steps down.

    Args:
        start_x: x of the first riser [m].
        tread_depth: Depth of each tread along x [m] (0.3: a 0.25 m foot
            plus margin).
        width: Width along y [m].
        center_y: Lateral centre [m].
        heights: Top-surface height of each step above the ground [m]
            (each > 0).  Default 5 cm risers, within THOR's knee torque
            (Sec. 5.2 notes it cannot step at significant heights).
        friction: Coulomb coefficient [-] (0.8).
        point_stiffness: [N/m] per contact point (stiff).
        relaxation_time: [s] (SAP).
        hunt_crossley_dissipation: [s/m] (lagged/similar).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    start_x: float = 0.5
    tread_depth: float = 0.3
    width: float = 1.0
    center_y: float = 0.0
    heights: list[float] = field(default_factory=lambda: [0.05, 0.10, 0.15])
    friction: float = 0.8
    point_stiffness: float = 1.0e7
    relaxation_time: float = 2.0e-3
    hunt_crossley_dissipation: float = 10.0
    features: list[FeatureConfig] = field(default_factory=list)


@dataclass
class BalanceBoard:
    """A board pivoting about a horizontal hinge, on flat stiff ground.

    The board is the body ``balance_board`` on the revolute joint
    ``balance_board_hinge`` to the world (Fig. 3.13, left).  Board frame
    B: x along the board's length (across the hinge), y along the hinge,
    z up; at ``yaw_deg = 0`` B is aligned with the world, so the hinge axis
    is world +y and the board pitches.  The hinge passes through
    ``(center_xy, hinge_height)``; the board's top face is at
    ``top_height`` when level.  A positive hinge angle (right-hand rule
    about the hinge axis) lowers the board's +x end.  The joint limit
    ``max_tilt_deg`` is the mechanical stop; it may not exceed the angle at
    which the board's end reaches the floor (board-floor contact is live,
    so a larger limit would make the floor the stop through a single
    box-vs-plane contact point).  With no hinge spring the board under a
    standing robot is an inverted pendulum: level only by symmetry or
    by control.

    Args:
        center_xy: Hinge position [m], world x, y (board centred on it).
        yaw_deg: Rotation of the board about world z [deg].
        length: Board length across the hinge [m] (0.6: a foot and margin
            each side of the pivot).
        width: Board width along the hinge [m] (0.5: two feet 0.2 m apart
            plus margin).
        thickness: Board thickness [m] (0.03, plywood).
        top_height: Height of the level board's top face [m].
        hinge_height: Height of the hinge axis [m] (default: the board's
            underside, a pivot directly below the board).
        mass: Board mass [kg].
        hinge_damping: Viscous hinge damping [N m s/rad] (1.0: a little
            friction in the pivot).
        hinge_stiffness: Torsional spring to level [N m/rad] (0: a free
            pivot, as in the experiment).
        max_tilt_deg: Joint limit +-[deg] (12 < the 13.5 deg at which the
            default board reaches the floor).
        friction: Coulomb coefficient [-], board and floor (wood and
            concrete with rubber, 0.7).
        point_stiffness: [N/m] per contact point, board and floor.
        relaxation_time: [s] (SAP).
        hunt_crossley_dissipation: [s/m] (lagged/similar).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    center_xy: list[float] = field(default_factory=lambda: [0.0, 0.0])
    yaw_deg: float = 0.0
    length: float = 0.6
    width: float = 0.5
    thickness: float = 0.03
    top_height: float = 0.10
    hinge_height: float = 0.07
    mass: float = 4.0
    hinge_damping: float = 1.0
    hinge_stiffness: float = 0.0
    max_tilt_deg: float = 12.0
    friction: float = 0.7
    point_stiffness: float = 1.0e7
    relaxation_time: float = 2.0e-3
    hunt_crossley_dissipation: float = 10.0
    features: list[FeatureConfig] = field(default_factory=list)


@dataclass
class Slope:
    """A flat inclined plane through the world origin: the ship deck.

    Surface height h(x, y) = tan(angle) (x cos(heading) + y sin(heading)):
    the deck rises along the horizontal direction ``heading_deg`` (from
    world +x towards +y).  The ex-USS Shadwell deck was low-friction epoxy
    warped by about 5 deg (Sec. 5.1).  A body stays put on it only if the
    pair friction is >= tan(angle) (0.0875 at 5 deg).

    Args:
        angle_deg: Inclination [deg], in [0, 45).
        heading_deg: Direction of steepest ascent [deg] about world z.
        friction: Coulomb coefficient [-] (epoxy deck, 0.3).
        point_stiffness: [N/m] per contact point (steel deck, stiff).
        relaxation_time: [s] (SAP).
        hunt_crossley_dissipation: [s/m] (lagged/similar).
        features: Plates, pits, debris and loose stones on this terrain
            [-] (a list of ``!Plate``, ``!Pit``, ``!Debris``,
            ``!LooseStones``; default none: the plain terrain).
    """

    angle_deg: float = 5.0
    heading_deg: float = 0.0
    friction: float = 0.3
    point_stiffness: float = 1.0e7
    relaxation_time: float = 2.0e-3
    hunt_crossley_dissipation: float = 10.0
    features: list[FeatureConfig] = field(default_factory=list)


#: The scenario schema's terrain field: a tagged union (``!Cement {}``...).
TerrainConfig = typing.Union[
    Cement, Grass, Gravel, CinderBlocks, Steps, BalanceBoard, Slope]
#: The concrete config classes, in the union's order.
TERRAIN_KINDS = typing.get_args(TerrainConfig)


@dataclass
class FootMaterial:
    """Contact material carried by the robot's foot spheres.

    Given to :func:`add_terrain`, it makes the terrain's registered
    material such that the (foot, terrain) *pair* has the configured
    friction, stiffness, relaxation time and dissipation exactly.

    Args:
        friction: Foot Coulomb coefficient [-].
        point_stiffness: Foot point stiffness [N/m]; must exceed every
            configured terrain stiffness (1e9 leaves them all reachable).
        relaxation_time: Foot relaxation time [s]; 0 recommended.
        hunt_crossley_dissipation: Foot H&C dissipation [s/m].
    """

    friction: float = 1.0
    point_stiffness: float = 1.0e9
    relaxation_time: float = 0.0
    hunt_crossley_dissipation: float = 0.0


#: The contact models the robot's soles support: four corner spheres with
#: point contact, or a compliant-hydroelastic pad (:class:`SoleContact`)
#: against rigid- or compliant-hydroelastic terrain.
CONTACT_MODELS = ("point", "hydroelastic_with_fallback")


def is_hydroelastic(contact_model: str) -> bool:
    """True if ``contact_model`` gives the soles a hydroelastic patch."""
    return contact_model == "hydroelastic_with_fallback"


@dataclass
class SoleContact:
    """The compliant-hydroelastic sole pad (``hydroelastic_with_fallback``).

    A thin box the size of the sole (0.25 x 0.14 m) whose bottom face is
    the sole bottom, replacing the four corner spheres: the contact is a
    pressure patch over the whole sole, so a sole on an edge or a stone
    touches where it really overlaps.  Drake's compliant box has a pressure
    that grows linearly from 0 at its surface to ``hydroelastic_modulus``
    at its medial surface, ``thickness / 2`` deep, so the pad's stiffness
    per unit area is ``2 E / thickness``.

    Args:
        hydroelastic_modulus: E [Pa], 2.5e6: with the 5 mm thickness a
            stiffness of 1e9 Pa/m, that of a 5 mm rubber tread of Young's
            modulus 5 MPa (p = E_y d / h) on THOR's rigid foot plate.  Under
            THOR (588 N on 0.035 m^2 a sole) it compresses 8 um in double
            support and 17 um in single support.  Measured at 294 N on
            cement, it holds the CoP 11.9 cm fore-aft of the sole centre
            (of 12.5 cm) and 6.1 cm sideways (of 7 cm) within 0.4 deg of
            tilt, so the controller's contact points, 1 cm inside the
            edges, stay reachable.  A softer pad (E = 2e6 with a 2 cm
            thickness, 2e8 Pa/m) tipped at 11.6 and 6.5 cm and needed 1 deg
            of tilt at 10 and 5.8 cm; with it the stance foot rolled
            10-14 deg after a touchdown while walking.
        thickness: h [m], 0.005: the tread.
        hunt_crossley_dissipation: d [s/m], 3 ("lagged" and "similar"
            only): impacts at 0.075 m/s, the touchdown speed, lose about
            a fifth of their rebound energy; at rest it adds no force.
        relaxation_time: tau [s] ("sap" only), 0: the pair's tau is the
            sum of the pad's and the terrain's, so the terrain's material
            (2 ms on stiff grounds) sets it.
        margin: [m] hydroelastic margin, 1e-4: the contact is found this
            far before the surfaces touch, so a sole resting on the ground
            does not flicker in and out of contact between steps.
        resolution_hint: [m] mesh resolution hint, 0.05 (Drake's box mesh
            follows the medial axis; the hint changes nothing for a box).
        pads_xy: [nx, ny] the pad as a grid of boxes, [1, 1].  Drake
            meshes a compliant box with four tetrahedra under its bottom
            face and applies each contact polygon's force at its centroid.
            Flat, the polygons' centroids sit a third of the way in from
            the edges; as the CoP moves out the sole tilts slightly, the
            patch shrinks and the polygons follow it, so one box reaches
            the figures above.  A finer grid adds little and costs much
            (``stand_double.yaml``'s real-time factor with the 2 cm pad:
            [1, 1] 0.52, [2, 2] 0.30, [3, 2] 0.24, [5, 3] 0.12; point
            contact 0.70).
    """

    hydroelastic_modulus: float = 2.5e6
    thickness: float = 0.005
    hunt_crossley_dissipation: float = 3.0
    relaxation_time: float = 0.0
    margin: float = 1.0e-4
    resolution_hint: float = 0.05
    pads_xy: list[int] = field(default_factory=lambda: [1, 1])


def validate_sole_contact(sole: SoleContact, prefix="plant.sole") -> None:
    """Raises ThorInputError naming the first bad field of ``sole``."""
    for name in ("hydroelastic_modulus", "thickness", "resolution_hint"):
        _positive(f"{prefix}.{name}", getattr(sole, name))
    for name in ("hunt_crossley_dissipation", "relaxation_time", "margin"):
        _nonneg(f"{prefix}.{name}", getattr(sole, name))
    if (len(sole.pads_xy) != 2 or
            not all(isinstance(n, int) and 1 <= n <= 20
                    for n in sole.pads_xy)):
        _fail(f"{prefix}.pads_xy", "must be two integers in [1, 20]",
              sole.pads_xy)
    if sole.thickness > 0.035:
        _fail(f"{prefix}.thickness", "must be <= 0.035 m (the sole block "
              "below the F/T sensor)", sole.thickness)


def make_sole_properties(sole: SoleContact, foot: FootMaterial):
    """Fresh ProximityProperties of a compliant-hydroelastic sole pad."""
    from pydrake.geometry import (AddCompliantHydroelasticProperties,
                                  AddContactMaterial, ProximityProperties)
    from pydrake.multibody.plant import CoulombFriction

    props = ProximityProperties()
    AddContactMaterial(
        dissipation=sole.hunt_crossley_dissipation,
        point_stiffness=foot.point_stiffness,
        friction=CoulombFriction(foot.friction, foot.friction),
        properties=props)
    props.AddProperty("material", "relaxation_time", sole.relaxation_time)
    AddCompliantHydroelasticProperties(sole.resolution_hint,
                                       sole.hydroelastic_modulus, props)
    props.AddProperty("hydroelastic", "margin", sole.margin)
    return props


@dataclass
class GravelPiece:
    """One gravel stone: geometry name (``terrain_gravel_NNNN``), box size
    [m], pose in world, tilt [rad]."""

    name: str
    size: np.ndarray
    X_WP: object  # pydrake.math.RigidTransform
    tilt_rad: float


@dataclass
class TerrainInfo:
    """What :func:`add_terrain` built.

    Attributes:
        kind: Config class name, e.g. ``"Grass"``.
        model_instance: The ``terrain`` ModelInstanceIndex (balance board).
        body_name: Body carrying the fixed geometry: ``world``.
        nominal_height: Ground height [m] at the world origin (unloaded).
        height_at: ``(x, y) -> z`` [m] of the unloaded nominal top surface
            (gravel: the base ground, stones excluded; balance board: the
            level board).
        material: The material registered on the terrain geometry (after
            solving for ``foot``, if given): keys friction,
            point_stiffness, relaxation_time, hunt_crossley_dissipation.
        balance_board_joint: Hinge joint name, or None.
        balance_board_body: Board body name, or None.
        hinge_axis_W: Unit hinge axis in world, or None.
        hinge_point_W: A point on the hinge axis in world [m], or None.
        gravel_pieces: The stones (Gravel only).
        contact_model: The contact model the terrain was built for.
        free_pieces: The free bodies of the features (loose stones and free
            debris), in body order.
        fixed_debris: The fixed debris pieces (geometry on the world).
    """

    kind: str
    model_instance: object
    body_name: str
    nominal_height: float
    height_at: Callable[[float, float], float]
    material: dict
    balance_board_joint: str | None = None
    balance_board_body: str | None = None
    hinge_axis_W: np.ndarray | None = None
    hinge_point_W: np.ndarray | None = None
    gravel_pieces: list[GravelPiece] = field(default_factory=list)
    contact_model: str = "point"
    free_pieces: list["FreePiece"] = field(default_factory=list)
    fixed_debris: list["FreePiece"] = field(default_factory=list)


@dataclass
class FreePiece:
    """A loose stone or debris piece.

    Attributes:
        name: Body name (free pieces: ``terrain_stone_NN``,
            ``terrain_debris_NN``) or geometry name (fixed debris).
        size: Box edges [m], the smallest vertical.
        X_WP: Initial pose in world (RigidTransform): lying flat on the
            surface below it.
        mass: [kg] (0 for fixed pieces).
        feature: Index of its feature in the terrain's ``features``.
    """

    name: str
    size: np.ndarray
    X_WP: object
    mass: float
    feature: int


# --------------------------------------------------------------------------
# Validation.
# --------------------------------------------------------------------------

def _fail(name: str, message: str, value) -> None:
    from thor_drake.schema import short

    raise ThorInputError(f"{name} {message}, got {short(value)}")


def _finite(name, value):
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        _fail(name, "must be finite", value)


def _positive(name, value):
    _finite(name, value)
    if not value > 0:
        _fail(name, "must be > 0", value)


def _nonneg(name, value):
    _finite(name, value)
    if not value >= 0:
        _fail(name, "must be >= 0", value)


def _vec(name, value, n):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, f"must be a list of {n} numbers", value)
    if arr.shape != (n,):
        _fail(name, f"must be a list of {n} numbers", value)
    _finite(name, arr)
    return arr


def _validate_material(prefix, config):
    _nonneg(f"{prefix}.friction", config.friction)
    _positive(f"{prefix}.point_stiffness", config.point_stiffness)
    _nonneg(f"{prefix}.relaxation_time", config.relaxation_time)
    _nonneg(f"{prefix}.hunt_crossley_dissipation",
            config.hunt_crossley_dissipation)


#: Most gravel stones: 4x the 800 default.  SceneGraph's build cost grows
#: quadratically with the stones (about 1 s for 800, 4 s for 1600, so about
#: 16 s here); 20 000 stones would take 10 minutes before the first step.
MAX_GRAVEL_PIECES = 3200
#: Largest gravel stone edge (m): 10 cm, twice the 5 cm default.  Stones are
#: half-buried under the soles' start height, so bigger ones start inside
#: the feet (100 m stones end the run in a NaN); larger obstacles are
#: cinder blocks or steps.
MAX_GRAVEL_PIECE_SIZE_M = 0.10
#: Most cinder blocks and steps: every one is a collision geometry of its
#: own; 100 is ten times the largest shipped layout.
MAX_TERRAIN_ITEMS = 100


#: Most free bodies (loose stones plus free debris) on one terrain: each
#: costs wall time every step.  Resting stones alone, wall time per
#: simulated second: 30 stones 1.5 s (hydroelastic) / 0.6 s (point),
#: 39 stones 2.3 s / 1.4 s, 60 stones 6.2 s / 2.0 s, on top of the robot.
MAX_FREE_PIECES = 40
#: Most features on one terrain (each pit adds ground boxes).
MAX_FEATURES = 20
#: Half-extent [m] of the flat grounds built of boxes (GROUND_BOX_SIZE).
GROUND_HALF_EXTENT = 0.5 * GROUND_BOX_SIZE[0]
#: Deepest pit [m]: the ground boxes are GROUND_BOX_SIZE[2] thick.
MAX_PIT_DEPTH = 0.5
#: Debris shapes.
DEBRIS_SHAPES = ("board", "stone")


def _validate_region(q, center, size):
    _vec(f"{q}.center_xy", center, 2)
    sz = _vec(f"{q}.size_xy", size, 2)
    if not np.all(sz > 0):
        _fail(f"{q}.size_xy", "must be > 0", size)


def _validate_sizes(q, lo_name, hi_name, lo, hi):
    _positive(f"{q}.{lo_name}", lo)
    _positive(f"{q}.{hi_name}", hi)
    if hi < lo:
        _fail(f"{q}.{hi_name}", f"must be >= {lo_name} ({lo})", hi)
    if hi > MAX_GRAVEL_PIECE_SIZE_M:
        _fail(f"{q}.{hi_name}", f"must be <= {MAX_GRAVEL_PIECE_SIZE_M} m",
              hi)


def validate_features(config, prefix: str) -> None:
    """Raises ThorInputError naming the first bad feature field."""
    feats = config.features
    if not isinstance(feats, list):
        _fail(f"{prefix}.features", "must be a list", feats)
    if len(feats) > MAX_FEATURES:
        _fail(f"{prefix}.features", f"must list at most {MAX_FEATURES} "
              "features", len(feats))
    kind = type(config).__name__
    for i, f in enumerate(feats):
        q = f"{prefix}.features[{i}]"
        if not isinstance(f, FEATURE_KINDS):
            _fail(q, f"must be one of "
                  f"{['!' + k.__name__ for k in FEATURE_KINDS]}", f)
        if isinstance(f, Plate):
            _validate_region(q, f.center_xy, f.size_xy)
            _positive(f"{q}.height", f.height)
            _finite(f"{q}.yaw_deg", f.yaw_deg)
        elif isinstance(f, Pit):
            if isinstance(config, (Slope, BalanceBoard)):
                raise ThorInputError(
                    f"{q}: a Pit is not possible on {kind} (a pit is a "
                    "hole in a flat ground; use Cement, Grass, Gravel, "
                    "CinderBlocks or Steps)")
            _validate_region(q, f.center_xy, f.size_xy)
            _positive(f"{q}.depth", f.depth)
            if f.depth > MAX_PIT_DEPTH:
                _fail(f"{q}.depth", f"must be <= {MAX_PIT_DEPTH} m",
                      f.depth)
            lo = np.asarray(f.center_xy) - 0.5 * np.asarray(f.size_xy)
            hi = np.asarray(f.center_xy) + 0.5 * np.asarray(f.size_xy)
            if np.any(lo <= -GROUND_HALF_EXTENT) or \
                    np.any(hi >= GROUND_HALF_EXTENT):
                _fail(f"{q}.center_xy", "must keep the pit inside the "
                      f"ground (|x|, |y| < {GROUND_HALF_EXTENT} m)",
                      f.center_xy)
        elif isinstance(f, Debris):
            _validate_region(q, f.center_xy, f.size_xy)
            if not isinstance(f.count, int) or isinstance(f.count, bool) \
                    or f.count < 1:
                _fail(f"{q}.count", "must be an int >= 1", f.count)
            if f.count > MAX_FREE_PIECES:
                _fail(f"{q}.count", f"must be <= {MAX_FREE_PIECES}",
                      f.count)
            if f.shape not in DEBRIS_SHAPES:
                _fail(f"{q}.shape", f"must be one of {DEBRIS_SHAPES}",
                      f.shape)
            if not isinstance(f.free, bool):
                _fail(f"{q}.free", "must be true or false", f.free)
            bs = _vec(f"{q}.board_size", f.board_size, 3)
            if not np.all(bs > 0):
                _fail(f"{q}.board_size", "must be > 0", f.board_size)
            if np.max(bs) > 1.0:
                _fail(f"{q}.board_size", "must be <= 1 m", f.board_size)
            _validate_sizes(q, "stone_size_min", "stone_size_max",
                            f.stone_size_min, f.stone_size_max)
            _positive(f"{q}.density", f.density)
        elif isinstance(f, LooseStones):
            pts = f.footholds_xy
            if not isinstance(pts, list):
                _fail(f"{q}.footholds_xy", "must be a list of [x, y]", pts)
            for j, xy in enumerate(pts):
                _vec(f"{q}.footholds_xy[{j}]", xy, 2)
            if not isinstance(f.per_foothold, int) or \
                    isinstance(f.per_foothold, bool) or f.per_foothold < 1:
                _fail(f"{q}.per_foothold", "must be an int >= 1",
                      f.per_foothold)
            if len(pts) * f.per_foothold > MAX_FREE_PIECES:
                _fail(f"{q}.per_foothold", "times the footholds must be "
                      f"<= {MAX_FREE_PIECES} stones", f.per_foothold)
            _nonneg(f"{q}.spread", f.spread)
            _validate_sizes(q, "size_min", "size_max", f.size_min,
                            f.size_max)
            _positive(f"{q}.density", f.density)
            _positive(f"{q}.hydroelastic_modulus", f.hydroelastic_modulus)
            _nonneg(f"{q}.friction", f.friction)
            if not isinstance(f.rigid, bool):
                _fail(f"{q}.rigid", "must be true or false", f.rigid)


def validate_terrain(config, prefix: str | None = None) -> None:
    """Raises ThorInputError naming the field of any out-of-range value.

    Args:
        config: one of :data:`TERRAIN_KINDS`.
        prefix: the key the fields are named under in messages (e.g.
            ``"terrain"`` in a scenario); default the class name.
    """
    if not isinstance(config, TERRAIN_KINDS):
        raise ThorInputError(
            f"{prefix or 'terrain'} must be one of "
            f"{[k.__name__ for k in TERRAIN_KINDS]}, got {config!r}")
    p = prefix or type(config).__name__
    _validate_material(p, config)
    validate_features(config, p)
    if isinstance(config, Grass):
        _positive(f"{p}.hydroelastic_modulus", config.hydroelastic_modulus)
        _positive(f"{p}.layer_thickness", config.layer_thickness)
        if config.layer_thickness > 0.5 * GROUND_BOX_SIZE[2]:
            _fail(f"{p}.layer_thickness",
                  f"must be <= {0.5 * GROUND_BOX_SIZE[2]} m",
                  config.layer_thickness)
    if isinstance(config, Gravel):
        _vec(f"{p}.center_xy", config.center_xy, 2)
        size = _vec(f"{p}.size_xy", config.size_xy, 2)
        if not np.all(size > 0):
            _fail(f"{p}.size_xy", "must be > 0", config.size_xy)
        if not isinstance(config.num_pieces, int) or config.num_pieces < 0:
            _fail(f"{p}.num_pieces", "must be an int >= 0", config.num_pieces)
        if config.num_pieces > MAX_GRAVEL_PIECES:
            _fail(f"{p}.num_pieces", f"must be <= {MAX_GRAVEL_PIECES}",
                  config.num_pieces)
        _positive(f"{p}.piece_size_min", config.piece_size_min)
        _positive(f"{p}.piece_size_max", config.piece_size_max)
        if config.piece_size_max > MAX_GRAVEL_PIECE_SIZE_M:
            _fail(f"{p}.piece_size_max",
                  f"must be <= {MAX_GRAVEL_PIECE_SIZE_M} m",
                  config.piece_size_max)
        if config.piece_size_max < config.piece_size_min:
            _fail(f"{p}.piece_size_max", "must be >= piece_size_min "
                  f"({config.piece_size_min})", config.piece_size_max)
        _nonneg(f"{p}.max_tilt_deg", config.max_tilt_deg)
        if config.max_tilt_deg > 90:
            _fail(f"{p}.max_tilt_deg", "must be <= 90", config.max_tilt_deg)
        _nonneg(f"{p}.embed_depth", config.embed_depth)
        if config.embed_depth > 0.5 * config.piece_size_max:
            _fail(f"{p}.embed_depth", "must be <= piece_size_max / 2 "
                  f"({0.5 * config.piece_size_max})", config.embed_depth)
    elif isinstance(config, CinderBlocks):
        if len(config.blocks) > MAX_TERRAIN_ITEMS:
            _fail(f"{p}.blocks", f"must list at most {MAX_TERRAIN_ITEMS} "
                  "blocks", len(config.blocks))
        for i, b in enumerate(config.blocks):
            q = f"{p}.blocks[{i}]"
            _vec(f"{q}.center_xy", b.center_xy, 2)
            size = _vec(f"{q}.size_xy", b.size_xy, 2)
            if not np.all(size > 0):
                _fail(f"{q}.size_xy", "must be > 0", b.size_xy)
            _positive(f"{q}.height", b.height)
            _finite(f"{q}.yaw_deg", b.yaw_deg)
    elif isinstance(config, Steps):
        _finite(f"{p}.start_x", config.start_x)
        _positive(f"{p}.tread_depth", config.tread_depth)
        _positive(f"{p}.width", config.width)
        _finite(f"{p}.center_y", config.center_y)
        if len(config.heights) > MAX_TERRAIN_ITEMS:
            _fail(f"{p}.heights", f"must list at most {MAX_TERRAIN_ITEMS} "
                  "steps", len(config.heights))
        for i, h in enumerate(config.heights):
            _positive(f"{p}.heights[{i}]", h)
    elif isinstance(config, BalanceBoard):
        _vec(f"{p}.center_xy", config.center_xy, 2)
        _finite(f"{p}.yaw_deg", config.yaw_deg)
        _positive(f"{p}.length", config.length)
        _positive(f"{p}.width", config.width)
        _positive(f"{p}.thickness", config.thickness)
        _positive(f"{p}.top_height", config.top_height)
        _nonneg(f"{p}.hinge_height", config.hinge_height)
        if config.hinge_height > config.top_height:
            _fail(f"{p}.hinge_height", "must be <= top_height "
                  f"({config.top_height})", config.hinge_height)
        if config.top_height - config.thickness < 0:
            _fail(f"{p}.thickness", "must be <= top_height "
                  f"({config.top_height})", config.thickness)
        _positive(f"{p}.mass", config.mass)
        _nonneg(f"{p}.hinge_damping", config.hinge_damping)
        _nonneg(f"{p}.hinge_stiffness", config.hinge_stiffness)
        _positive(f"{p}.max_tilt_deg", config.max_tilt_deg)
        limit = math.degrees(_board_floor_angle(config))
        if config.max_tilt_deg > limit:
            _fail(f"{p}.max_tilt_deg", "must not exceed the angle at which "
                  f"the board reaches the floor ({limit:.2f} deg)",
                  config.max_tilt_deg)
    elif isinstance(config, Slope):
        _nonneg(f"{p}.angle_deg", config.angle_deg)
        if not config.angle_deg < 45:
            _fail(f"{p}.angle_deg", "must be < 45", config.angle_deg)
        _finite(f"{p}.heading_deg", config.heading_deg)


def _board_floor_angle(config: BalanceBoard) -> float:
    """Tilt [rad] at which the board's lower end edge touches the floor."""
    # Lowest point of the tilted board: its bottom end edge, at distance
    # r from the hinge in the board's x-z plane.
    half = 0.5 * config.length
    dz = config.top_height - config.thickness - config.hinge_height  # <= 0?
    # Bottom end edge relative to hinge: (half, dz); rotated by theta its
    # height is hinge_height + dz cos(theta) - half sin(theta).
    r = math.hypot(half, dz)
    phi = math.atan2(dz, half)
    s = (config.hinge_height) / r
    if s >= 1.0:
        return math.pi / 2
    return math.asin(s) + phi


# --------------------------------------------------------------------------
# Pair-material helpers.
# --------------------------------------------------------------------------

def combined_friction(mu_a: float, mu_b: float) -> float:
    """Drake's pair friction rule 2 mu_a mu_b / (mu_a + mu_b)."""
    if mu_a + mu_b == 0:
        return 0.0
    return 2.0 * mu_a * mu_b / (mu_a + mu_b)


def combined_stiffness(k_a: float, k_b: float) -> float:
    """Drake's pair point-stiffness rule (springs in series)."""
    return k_a * k_b / (k_a + k_b)


def terrain_material(config, foot: FootMaterial | None = None) -> dict:
    """The material to register on ``config``'s geometry.

    Without ``foot`` it is the configured values.  With ``foot`` it is
    solved so that Drake's pair rules give the configured values for the
    (foot, terrain) pair; raises ThorInputError if that is impossible
    (foot softer than the target, foot tau above it, ...).
    """
    p = type(config).__name__
    mu, k = config.friction, config.point_stiffness
    tau, d = config.relaxation_time, config.hunt_crossley_dissipation
    if foot is None:
        return dict(friction=mu, point_stiffness=k, relaxation_time=tau,
                    hunt_crossley_dissipation=d)
    mu_f, k_f = foot.friction, foot.point_stiffness
    if mu == 0:
        mu_t = 0.0
    elif mu < 2 * mu_f:
        mu_t = mu * mu_f / (2 * mu_f - mu)
    else:
        raise ThorInputError(
            f"{p}.friction {mu} is unreachable with foot friction {mu_f} "
            f"(pair friction < 2 x foot friction)")
    if not k < k_f:
        raise ThorInputError(
            f"{p}.point_stiffness {k} is unreachable with foot stiffness "
            f"{k_f} (pair stiffness < foot stiffness)")
    k_t = k * k_f / (k_f - k)
    tau_t = tau - foot.relaxation_time
    if tau_t < 0:
        raise ThorInputError(
            f"{p}.relaxation_time {tau} is unreachable with foot relaxation "
            f"time {foot.relaxation_time} (pair tau = sum)")
    d_t = (d * (k_f + k_t) - k_t * foot.hunt_crossley_dissipation) / k_f
    if d_t < 0:
        raise ThorInputError(
            f"{p}.hunt_crossley_dissipation {d} is unreachable with foot "
            f"dissipation {foot.hunt_crossley_dissipation}")
    return dict(friction=mu_t, point_stiffness=k_t, relaxation_time=tau_t,
                hunt_crossley_dissipation=d_t)


def make_proximity_properties(material: dict):
    """Fresh ProximityProperties carrying ``material`` (point contact)."""
    from pydrake.geometry import AddContactMaterial, ProximityProperties
    from pydrake.multibody.plant import CoulombFriction

    props = ProximityProperties()
    AddContactMaterial(
        dissipation=material["hunt_crossley_dissipation"],
        point_stiffness=material["point_stiffness"],
        friction=CoulombFriction(material["friction"], material["friction"]),
        properties=props)
    props.AddProperty("material", "relaxation_time",
                      material["relaxation_time"])
    return props


# --------------------------------------------------------------------------
# Geometry.
# --------------------------------------------------------------------------

_COLORS = {
    "Cement": [0.62, 0.62, 0.60, 1.0],
    "Grass": [0.30, 0.55, 0.20, 1.0],
    "Gravel": [0.55, 0.52, 0.48, 1.0],
    "stone": [0.45, 0.43, 0.40, 1.0],
    "block": [0.70, 0.70, 0.68, 1.0],
    "board": [0.72, 0.55, 0.33, 1.0],
    "Slope": [0.45, 0.50, 0.55, 1.0],
    "plate": [0.35, 0.40, 0.50, 1.0],
}


class _Builder:
    """Registers geometry on the world body with one material."""

    def __init__(self, plant, props, kind):
        self.plant = plant
        self.props = props
        self.kind = kind
        self.instance = plant.AddModelInstance(TERRAIN_MODEL_INSTANCE)
        self.body = plant.world_body()

    def collision(self, X, shape, name, body=None, props=None):
        from pydrake.geometry import ProximityProperties

        body = body or self.body
        self.plant.RegisterCollisionGeometry(
            body, X, shape, GEOMETRY_PREFIX + name,
            ProximityProperties(props or self.props))

    def visual(self, X, shape, name, color, body=None):
        body = body or self.body
        self.plant.RegisterVisualGeometry(
            body, X, shape, GEOMETRY_PREFIX + name,
            np.asarray(color, dtype=float))

    def box(self, X, size, name, color, body=None, props=None):
        from pydrake.geometry import Box

        shape = Box(*size)
        self.collision(X, shape, name, body, props)
        self.visual(X, shape, name + "_visual", color, body)

    def ground_with_pits(self, color, pits):
        """Flat box ground (top z = 0, GROUND_BOX_SIZE) with a hole for
        each pit and a floor box in it.

        The ground's rectangle is cut along every pit edge into cells;
        the cells outside all pits are merged along x into boxes.  Pit
        floors are boxes of the pit's footprint, top at -depth.
        """
        from pydrake.math import RigidTransform

        if not pits:
            self.ground(color, as_box=True)
            return
        e = GROUND_HALF_EXTENT
        lz = GROUND_BOX_SIZE[2]
        xs = {-e, e}
        ys = {-e, e}
        for f in pits:
            for k, cuts in ((0, xs), (1, ys)):
                cuts.add(f.center_xy[k] - 0.5 * f.size_xy[k])
                cuts.add(f.center_xy[k] + 0.5 * f.size_xy[k])
        xs, ys = sorted(xs), sorted(ys)

        def in_pit(x, y):
            return any(abs(x - f.center_xy[0]) < 0.5 * f.size_xy[0] and
                       abs(y - f.center_xy[1]) < 0.5 * f.size_xy[1]
                       for f in pits)

        n = 0
        for j in range(len(ys) - 1):
            y0, y1 = ys[j], ys[j + 1]
            run = None
            for i in range(len(xs)):
                solid = i < len(xs) - 1 and not in_pit(
                    0.5 * (xs[i] + xs[i + 1]), 0.5 * (y0 + y1))
                if solid and run is None:
                    run = xs[i]
                elif not solid and run is not None:
                    x0, x1 = run, xs[i]
                    self.box(RigidTransform([0.5 * (x0 + x1),
                                             0.5 * (y0 + y1), -0.5 * lz]),
                             [x1 - x0, y1 - y0, lz], f"ground_{n}", color)
                    n += 1
                    run = None
        for k, f in enumerate(pits):
            h = lz - f.depth
            self.box(RigidTransform([f.center_xy[0], f.center_xy[1],
                                     -f.depth - 0.5 * h]),
                     [f.size_xy[0], f.size_xy[1], h], f"pit_floor_{k}",
                     color)

    def ground(self, color, X_WG=None, *, as_box=False):
        """Ground whose surface is the xy plane of X_WG (default identity).

        A HalfSpace on the world body, unless ``as_box``: then a box
        GROUND_BOX_SIZE (top face on the surface).  Terrains with other
        fixed geometry (stones, blocks, plates) use the box.  A HalfSpace
        in the same broadphase tree as other geometry crashes Drake 1.51.1
        at random (most likely because FCL builds its trees by sorting
        bounding-box centres, and the HalfSpace's infinite box has none).
        Anchored next to a few hundred boxes it segfaulted in
        RegisterCollisionGeometry.
        On a welded body (a dynamic geometry, in the tree with the robot's)
        it segfaulted in 4 of 6 runs of the ``walk_gravel.yaml`` smoke test
        while SceneGraph copied its geometry state (``SetRandomContext``),
        and passed the other runs: which runs crash depends on memory
        layout.  The box costs more per step under a compliant sole pad
        (docs/terrain.md).
        """
        from pydrake.geometry import Box, HalfSpace
        from pydrake.math import RigidTransform

        X_WG = X_WG if X_WG is not None else RigidTransform()
        if as_box:
            lz = GROUND_BOX_SIZE[2]
            X_WB = X_WG @ RigidTransform([0.0, 0.0, -0.5 * lz])
            self.box(X_WB, GROUND_BOX_SIZE, "ground", color)
            return
        self.collision(X_WG, HalfSpace(), "ground")
        e = GROUND_VISUAL_HALF_EXTENT
        t = GROUND_VISUAL_THICKNESS
        X_GV = RigidTransform([0.0, 0.0, -0.5 * t])
        self.visual(X_WG @ X_GV, Box(2 * e, 2 * e, t), "ground_visual", color)


def _flat(z=0.0):
    return lambda x, y: z


def _rz(deg):
    from pydrake.math import RotationMatrix

    return RotationMatrix.MakeZRotation(math.radians(deg))


def _gravel_layout(config: Gravel, random_seed: int) -> list[GravelPiece]:
    """The stones: a pure function of (config, random_seed)."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform, RotationMatrix

    rng = np.random.default_rng(random_seed)
    cx, cy = config.center_xy
    sx, sy = config.size_xy
    pieces = []
    max_tilt = math.radians(config.max_tilt_deg)
    for i in range(config.num_pieces):
        size = rng.uniform(config.piece_size_min, config.piece_size_max, 3)
        x = cx + rng.uniform(-0.5, 0.5) * sx
        y = cy + rng.uniform(-0.5, 0.5) * sy
        yaw = rng.uniform(0.0, 2 * math.pi)
        tilt = rng.uniform(0.0, max_tilt)
        axis_angle = rng.uniform(0.0, 2 * math.pi)
        axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
        R = (RotationMatrix(AngleAxis(tilt, axis))
             @ RotationMatrix.MakeZRotation(yaw))
        pieces.append(GravelPiece(
            name=f"gravel_{i:04d}", size=size,
            X_WP=RigidTransform(R, [x, y, -config.embed_depth]),
            tilt_rad=tilt))
    return pieces


def add_terrain(plant, scene_graph, config, *, random_seed: int = 0,
                foot: FootMaterial | None = None,
                contact_model: str = "point",
                footholds=None, prefix: str | None = None) -> TerrainInfo:
    """Registers ``config``'s terrain on ``plant`` (before Finalize).

    Args:
        plant: A MultibodyPlant registered with ``scene_graph``, not yet
            finalized.
        scene_graph: Its SceneGraph (kept for symmetry with the other
            ``Add*`` functions; geometry goes through the plant).
        config: One of :data:`TerrainConfig`; validated here.
        random_seed: Seed of the random layouts (Gravel stones, debris,
            loose stones).
        foot: If given, the foot spheres' material; the terrain's material
            is then solved so that the pair has the configured values (see
            :func:`terrain_material`).
        contact_model: The plant's contact model (:data:`CONTACT_MODELS`).
            With ``"hydroelastic_with_fallback"`` the stiff geometry is
            also rigid-hydroelastic, so a compliant sole pad
            (:class:`SoleContact`) touches it with a pressure patch, and
            Grass is a compliant layer; the point-contact material stays
            for every other contact.
        footholds: Sole centres [m], ``[(x, y), ...]``, of a walking plan:
            where a :class:`LooseStones` feature with no ``footholds_xy``
            puts its stones.  Ignored otherwise.
        prefix: The key the config is named under in error messages (the
            station passes ``"terrain"``); default the class name.

    Returns:
        A :class:`TerrainInfo`.

    Raises:
        ThorInputError: bad config (the message names the field).
    """
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import (FixedOffsetFrame, RevoluteJoint,
                                        RevoluteSpring, SpatialInertia)

    del scene_graph  # geometry is registered through the plant.
    validate_terrain(config, prefix)
    if plant.is_finalized():
        raise RuntimeError("add_terrain must be called before Finalize()")
    kind = type(config).__name__
    key = prefix or kind
    if contact_model not in CONTACT_MODELS:
        raise ThorInputError(
            f"contact_model must be one of {CONTACT_MODELS}, got "
            f"{contact_model!r}")
    hydro = is_hydroelastic(contact_model)
    feats = list(config.features)
    pits = [f for f in feats if isinstance(f, Pit)]
    if hydro and isinstance(config, Grass) and pits:
        i = feats.index(pits[0])
        raise ThorInputError(
            f"{key}.features[{i}]: a Pit is not possible on Grass with "
            "hydroelastic contact (the compliant layer is one slab "
            "without holes); use point contact or another ground")
    # Stiff features need a box ground: anchored boxes next to an
    # anchored HalfSpace segfault Drake 1.51.1 (see _Builder.ground).
    stiff_features = any(
        isinstance(f, (Plate, Pit)) or (isinstance(f, Debris) and
                                        not f.free) for f in feats)
    material = terrain_material(config, foot)
    props = make_proximity_properties(material)
    if hydro:
        from pydrake.geometry import AddRigidHydroelasticProperties

        AddRigidHydroelasticProperties(props)
    b = _Builder(plant, props, kind)
    info = TerrainInfo(kind=kind, model_instance=b.instance,
                       body_name=plant.world_body().name(),
                       nominal_height=0.0,
                       height_at=_flat(0.0), material=material,
                       contact_model=contact_model)
    floor = _pit_floor(pits)        # base ground height, pits included
    base = floor                    # the terrain's own surface
    plane = _flat(0.0)              # the surface without any feature

    if isinstance(config, Grass) and hydro:
        from pydrake.common import MemoryFile
        from pydrake.geometry import (AddCompliantHydroelasticProperties,
                                      Box, InMemoryMesh, Mesh)

        gprops = make_proximity_properties(material)
        # The hint is unused for a volume mesh given as a VTK file.
        AddCompliantHydroelasticProperties(
            GRASS_MESH_SPACING, config.hydroelastic_modulus, gprops)
        t = config.layer_thickness
        layer = Mesh(InMemoryMesh(mesh_file=MemoryFile(
            grass_layer_vtk(t), ".vtk", "grass_layer")))
        b.collision(RigidTransform(), layer, "ground", props=gprops)
        size = (GROUND_BOX_SIZE[0], GROUND_BOX_SIZE[1], 2 * t)
        b.visual(RigidTransform([0.0, 0.0, -t]), Box(*size),
                 "ground_visual", _COLORS[kind])
    elif isinstance(config, (Cement, Grass)):
        if stiff_features:
            b.ground_with_pits(_COLORS[kind], pits)
        else:
            b.ground(_COLORS[kind])
    elif isinstance(config, Gravel):
        b.ground_with_pits(_COLORS["Cement"], pits)
    elif isinstance(config, CinderBlocks):
        b.ground_with_pits(_COLORS["Cement"], pits)
        boxes = []
        for i, blk in enumerate(config.blocks):
            X = RigidTransform(_rz(blk.yaw_deg),
                               [blk.center_xy[0], blk.center_xy[1],
                                0.5 * blk.height])
            size = [blk.size_xy[0], blk.size_xy[1], blk.height]
            b.box(X, size, f"cinder_block_{i}", _COLORS["block"])
            boxes.append((X, size))
        base = _boxes_height(boxes, floor)
    elif isinstance(config, Steps):
        b.ground_with_pits(_COLORS["Cement"], pits)
        boxes = []
        for i, h in enumerate(config.heights):
            x = config.start_x + (i + 0.5) * config.tread_depth
            X = RigidTransform([x, config.center_y, 0.5 * h])
            size = [config.tread_depth, config.width, h]
            b.box(X, size, f"step_{i}", _COLORS["block"])
            boxes.append((X, size))
        base = _boxes_height(boxes, floor)
    elif isinstance(config, BalanceBoard):
        if stiff_features:
            b.ground_with_pits(_COLORS["Cement"], [])
        else:
            b.ground(_COLORS["Cement"])
        R_WH = _rz(config.yaw_deg)
        p_WH = [config.center_xy[0], config.center_xy[1],
                config.hinge_height]
        X_WH = RigidTransform(R_WH, p_WH)
        # Board body frame B = hinge frame at q = 0; the box centre sits
        # above the hinge by (top - thickness/2 - hinge_height).
        dz = config.top_height - 0.5 * config.thickness - config.hinge_height
        size = [config.length, config.width, config.thickness]
        M_BBcm = SpatialInertia.SolidBoxWithMass(config.mass, *size)
        M_BBo = M_BBcm.Shift([0.0, 0.0, -dz])
        board = plant.AddRigidBody(BALANCE_BOARD_BODY, b.instance, M_BBo)
        hinge_frame = plant.AddFrame(FixedOffsetFrame(
            "balance_board_hinge_parent", plant.world_frame(), X_WH))
        limit = math.radians(config.max_tilt_deg)
        joint = plant.AddJoint(RevoluteJoint(
            BALANCE_BOARD_JOINT, hinge_frame, board.body_frame(),
            [0.0, 1.0, 0.0], -limit, limit, config.hinge_damping))
        if config.hinge_stiffness > 0:
            plant.AddForceElement(
                RevoluteSpring(joint, 0.0, config.hinge_stiffness))
        b.box(RigidTransform([0.0, 0.0, dz]), size, "balance_board",
              _COLORS["board"], body=board)
        info.balance_board_joint = BALANCE_BOARD_JOINT
        info.balance_board_body = BALANCE_BOARD_BODY
        info.hinge_axis_W = R_WH.col(1).copy()
        info.hinge_point_W = np.array(p_WH)
        X_WTop = RigidTransform(R_WH, [p_WH[0], p_WH[1], config.top_height])
        base = _boxes_height([(
            X_WTop @ RigidTransform([0, 0, -0.5 * config.thickness]),
            size)], floor)
    elif isinstance(config, Slope):
        th = math.radians(config.angle_deg)
        psi = math.radians(config.heading_deg)
        R_WD = slope_rotation(config)
        b.ground(_COLORS["Slope"], RigidTransform(R_WD, [0.0, 0.0, 0.0]),
                 as_box=stiff_features)
        t = math.tan(th)
        c, s = math.cos(psi), math.sin(psi)
        plane = lambda x, y: t * (x * c + y * s)  # noqa: E731
        base = plane
    else:  # pragma: no cover (validate_terrain rejects other types)
        raise AssertionError(kind)

    # Plates: boxes on the base ground (on Slope, on the deck).
    R_WS = slope_rotation(config) if isinstance(config, Slope) else None
    plates = []
    for i, f in enumerate(feats):
        if not isinstance(f, Plate):
            continue
        x, y = f.center_xy
        R = _rz(f.yaw_deg) if R_WS is None else R_WS @ _rz(f.yaw_deg)
        p0 = np.array([x, y, plane(x, y)])
        X = RigidTransform(R, p0 + R.matrix()[:, 2] * (0.5 * f.height))
        size = [f.size_xy[0], f.size_xy[1], f.height]
        b.box(X, size, f"plate_{i}", _COLORS["plate"])
        plates.append((X, size))
    info.height_at = _with_plates(base, plates)
    info.nominal_height = info.height_at(*_nominal_xy(config))

    # Pieces lying on the surface: debris and loose stones.
    _add_pieces(plant, b, config, info, plane, hydro, key, random_seed,
                footholds)
    if isinstance(config, Gravel):
        info.gravel_pieces = _gravel_layout(config, random_seed)
        kept = []
        for piece in info.gravel_pieces:
            if not _gravel_piece_clear(piece, info, plane):
                continue
            b.box(piece.X_WP, piece.size, piece.name, _COLORS["stone"])
            piece.name = GEOMETRY_PREFIX + piece.name  # as registered
            kept.append(piece)
        info.gravel_pieces = kept
    return info


#: Grid spacing [m] of the grass layer's tetrahedral mesh in its fine
#: region: a 0.25 x 0.14 m sole meets a few cells, so each contact polygon
#: is small enough that Drake's one-point-per-polygon force keeps the tilt
#: stiffness at 0.86-0.91 of Winkler's (static); 0.1 m gives 0.93-0.97 but
#: takes 14 s to build; Drake's box mesh gives 0.79 (0.65-0.74 simulated).
GRASS_MESH_SPACING = 0.25
#: The fine region [m], ((x_min, x_max), (y_min, y_max)): the walking area
#: of the shipped scenarios with metres to spare.  Outside it, up to the
#: layer's edges at +-10 m, 5 cells per side (still linear in depth, with
#: a coarser tilt quadrature).
GRASS_FINE_REGION = ((-3.0, 7.0), (-3.0, 3.0))


def _grid_axis(lo, hi, fine_lo, fine_hi, h, coarse=5):
    n = max(1, int(round((fine_hi - fine_lo) / h)))
    return np.concatenate([np.linspace(lo, fine_lo, coarse + 1)[:-1],
                           np.linspace(fine_lo, fine_hi, n + 1),
                           np.linspace(fine_hi, hi, coarse + 1)[1:]])


@functools.lru_cache(maxsize=8)
def grass_layer_vtk(thickness: float) -> str:
    """The grass layer as a VTK tetrahedral mesh (legacy ASCII): the slab
    |x|, |y| <= GROUND_HALF_EXTENT, -2 thickness <= z <= 0, on a tensor grid
    (GRASS_MESH_SPACING in GRASS_FINE_REGION) with vertex layers at
    z = 0, -thickness, -2 thickness; each hexahedron is split into 6 tets
    about its main diagonal (conforming across cells).

    Drake gives a compliant volume mesh the pressure E d / d_max, d the
    vertex's distance to the boundary: 0 on the top and bottom faces, E on
    the middle layer, so p = E s / thickness at depth s.
    """
    e = GROUND_HALF_EXTENT
    (x0, x1), (y0, y1) = GRASS_FINE_REGION
    xs = _grid_axis(-e, e, x0, x1, GRASS_MESH_SPACING)
    ys = _grid_axis(-e, e, y0, y1, GRASS_MESH_SPACING)
    zs = np.array([-2.0 * thickness, -thickness, 0.0])
    nx, ny, nz = len(xs), len(ys), len(zs)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    i, j, k = (a.ravel() for a in np.meshgrid(
        np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1),
        indexing="ij"))

    def vid(di, dj, dk):
        return ((i + di) * ny + (j + dj)) * nz + (k + dk)

    v = [vid(*c) for c in ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                           (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))]
    tets = np.concatenate([
        np.stack([v[0], v[a], v[b], v[6]], axis=1)
        for a, b in ((1, 2), (2, 3), (3, 7), (7, 4), (4, 5), (5, 1))])
    p = pts[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0],
                                         p[:, 2] - p[:, 0]),
                    p[:, 3] - p[:, 0])
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]  # positive volume
    lines = ["# vtk DataFile Version 3.0", "grass layer", "ASCII",
             "DATASET UNSTRUCTURED_GRID", f"POINTS {len(pts)} double"]
    lines += [f"{a:.9g} {b:.9g} {c:.9g}" for a, b, c in pts]
    lines.append(f"CELLS {len(tets)} {5 * len(tets)}")
    lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in tets]
    lines.append(f"CELL_TYPES {len(tets)}")
    lines += ["10"] * len(tets)
    return "\n".join(lines) + "\n"


def _nominal_xy(config):
    if isinstance(config, BalanceBoard):
        return tuple(config.center_xy)
    return (0.0, 0.0)


def _pit_floor(pits):
    """Base-ground height function: 0, or the shallowest floor of the pits
    containing (x, y)."""
    if not pits:
        return _flat(0.0)

    def floor(x, y):
        z = None
        for f in pits:
            if abs(x - f.center_xy[0]) < 0.5 * f.size_xy[0] and \
                    abs(y - f.center_xy[1]) < 0.5 * f.size_xy[1]:
                z = -f.depth if z is None else max(z, -f.depth)
        return 0.0 if z is None else z
    return floor


def _with_plates(base, plates):
    """Height function: the highest of ``base`` and the plate tops."""
    if not plates:
        return base
    tops = []
    for X, size in plates:
        n = X.rotation().matrix()[:, 2].copy()
        p_top = X @ np.array([0.0, 0.0, 0.5 * size[2]])
        tops.append((X.inverse(), n, p_top, size))

    def height_at(x, y):
        z = base(x, y)
        for X_PW, n, p_top, size in tops:
            zt = p_top[2] - (n[0] * (x - p_top[0])
                             + n[1] * (y - p_top[1])) / n[2]
            q = X_PW @ np.array([x, y, zt])
            if abs(q[0]) <= 0.5 * size[0] and abs(q[1]) <= 0.5 * size[1]:
                z = max(z, zt)
        return z
    return height_at


def _footprint(size, x, y, yaw):
    """xy of the 4 corners and the centre of a box footprint."""
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(x, y)]
    for sx in (-0.5, 0.5):
        for sy in (-0.5, 0.5):
            u, v = sx * size[0], sy * size[1]
            pts.append((x + c * u - s * v, y + s * u + c * v))
    return pts


def _level_under(info, plane, pts) -> bool:
    """True if the feature offset (surface minus the plain terrain plane) is
    the same at every point: nothing straddles an edge."""
    off = [info.height_at(x, y) - plane(x, y) for x, y in pts]
    return max(off) - min(off) < 1e-9


def _gravel_piece_clear(piece, info, plane) -> bool:
    """A fixed Gravel stone is kept unless it meets a feature: a plate, a
    pit (its disc is not all at the plain level) or a debris piece or
    loose stone (their bounding discs overlap)."""
    x, y = piece.X_WP.translation()[:2]
    r = 0.5 * float(np.linalg.norm(piece.size))
    pts = [(x, y)] + [(x + r * math.cos(a), y + r * math.sin(a))
                      for a in np.linspace(0, 2 * math.pi, 8,
                                           endpoint=False)]
    if not _level_under(info, plane, pts) or \
            info.height_at(x, y) - plane(x, y) != 0.0:
        return False
    for q in info.free_pieces + info.fixed_debris:
        d = np.linalg.norm(q.X_WP.translation()[:2] - [x, y])
        if d < r + 0.5 * float(np.linalg.norm(q.size[:2])):
            return False
    return True


#: Radius [m] of the 4 spheres under a loose piece (point contact only).
PIECE_SPHERE_RADIUS = 0.002
#: Point-contact material of loose pieces: stiff, like the stiff grounds
#: (friction from the feature).
PIECE_POINT_STIFFNESS = 1.0e7
PIECE_RELAXATION_TIME = 2.0e-3
PIECE_HUNT_CROSSLEY_DISSIPATION = 10.0
#: Mesh resolution hint of a compliant stone, over its smallest edge: 0.25
#: makes its rounded bottom fine enough that a resting stone sinks 0.2 mm
#: into rigid ground (a 1e8 Pa stone; hint = edge: 0.7 mm, a pointed
#: bottom).
STONE_RESOLUTION_FRACTION = 0.25
#: Tries per piece to find a seeded spot that overlaps nothing.
_PLACEMENT_TRIES = 400


def _piece_props(hydro, friction, modulus, size, rigid=False):
    from pydrake.geometry import (AddCompliantHydroelasticProperties,
                                  AddRigidHydroelasticProperties)

    props = make_proximity_properties(dict(
        friction=friction, point_stiffness=PIECE_POINT_STIFFNESS,
        relaxation_time=PIECE_RELAXATION_TIME,
        hunt_crossley_dissipation=PIECE_HUNT_CROSSLEY_DISSIPATION))
    hint = STONE_RESOLUTION_FRACTION * float(min(size))
    if hydro and rigid:
        AddRigidHydroelasticProperties(hint, props)
    elif hydro:
        AddCompliantHydroelasticProperties(hint, modulus, props)
    return props


def _add_pieces(plant, b, config, info, plane, hydro, key, random_seed,
                footholds):
    """Seeded debris and loose stones, lying flat, not overlapping."""
    from pydrake.geometry import Box, Ellipsoid, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import SpatialInertia

    R_WS = slope_rotation(config) if isinstance(config, Slope) else None
    placed = []          # (xy, radius)
    n_free = 0
    counts = {}
    for i, f in enumerate(config.features):
        if not isinstance(f, (Debris, LooseStones)):
            continue
        q = f"{key}.features[{i}]"
        rng = np.random.default_rng([random_seed, i + 1])
        if isinstance(f, Debris):
            spots = [(f.center_xy, f.size_xy, f.count, "box")]
        else:
            pts = f.footholds_xy or (
                [list(map(float, p)) for p in footholds]
                if footholds is not None else [])
            if not pts:
                raise ThorInputError(
                    f"{q}.footholds_xy is empty and no footholds were "
                    "given (a walking plan): list the sole centres "
                    "[[x, y], ...] where the stones go")
            spots = [(p, 2 * f.spread, f.per_foothold, "disc")
                     for p in pts]
        free = f.free if isinstance(f, Debris) else True
        for center, extent, count, region in spots:
            for _ in range(count):
                size = _piece_size(f, rng)
                r = 0.5 * math.hypot(size[0], size[1])
                for _try in range(_PLACEMENT_TRIES):
                    if region == "box":
                        x = center[0] + rng.uniform(-0.5, 0.5) * extent[0]
                        y = center[1] + rng.uniform(-0.5, 0.5) * extent[1]
                    else:
                        rho = 0.5 * extent * math.sqrt(rng.uniform())
                        a = rng.uniform(0.0, 2 * math.pi)
                        x = center[0] + rho * math.cos(a)
                        y = center[1] + rho * math.sin(a)
                    yaw = rng.uniform(0.0, math.pi)
                    if all(math.hypot(x - p[0], y - p[1]) > r + pr + 0.002
                           for p, pr in placed) and _level_under(
                               info, plane, _footprint(size, x, y, yaw)):
                        break
                else:
                    raise ThorInputError(
                        f"{q}: cannot place its pieces without overlap "
                        "or straddling an edge (enlarge the region or "
                        "spread, or lower the count)")
                placed.append(((x, y), r))
                R = _rz(math.degrees(yaw))
                if R_WS is not None:
                    R = R_WS @ R
                lift = 0.5 * size[2]
                if free and not hydro and isinstance(f, Debris) and \
                        f.shape == "board":
                    lift += PIECE_SPHERE_RADIUS
                p = np.array([x, y, info.height_at(x, y)])
                X_WP = RigidTransform(R, p + R.matrix()[:, 2] * lift)
                if not free:
                    name = f"debris_{i}_{len(info.fixed_debris):02d}"
                    b.box(X_WP, size, name, _COLORS["board"])
                    info.fixed_debris.append(FreePiece(
                        GEOMETRY_PREFIX + name, size, X_WP, 0.0, i))
                    continue
                n_free += 1
                if n_free > MAX_FREE_PIECES:
                    raise ThorInputError(
                        f"{key}.features: at most {MAX_FREE_PIECES} free "
                        "pieces (loose stones and free debris) in all")
                stone = isinstance(f, LooseStones)
                ls = f if stone else LooseStones()
                stem = "stone" if stone else "debris"
                counts[stem] = counts.get(stem, -1) + 1
                name = f"{GEOMETRY_PREFIX}{stem}_{counts[stem]:02d}"
                board = isinstance(f, Debris) and f.shape == "board"
                if board:
                    shape = Box(*size)
                    mass = f.density * float(np.prod(size))
                    M = SpatialInertia.SolidBoxWithMass(mass, *size)
                else:
                    shape = Ellipsoid(*(0.5 * size))
                    mass = f.density * math.pi / 6 * float(np.prod(size))
                    M = SpatialInertia.SolidEllipsoidWithMass(
                        mass, *(0.5 * size))
                body = plant.AddRigidBody(name, b.instance, M)
                plant.SetDefaultFloatingBaseBodyPose(body, X_WP)
                props = _piece_props(hydro, ls.friction,
                                     ls.hydroelastic_modulus, size,
                                     rigid=stone and ls.rigid)
                plant.RegisterCollisionGeometry(
                    body, RigidTransform(), shape, name, props)
                plant.RegisterVisualGeometry(
                    body, RigidTransform(), shape, name + "_visual",
                    np.asarray(_COLORS["stone" if not board else "board"]))
                if board and not hydro:
                    rs = PIECE_SPHERE_RADIUS
                    for sx in (-1, 1):
                        for sy in (-1, 1):
                            c = [sx * (0.5 * size[0] - rs),
                                 sy * (0.5 * size[1] - rs),
                                 -0.5 * size[2]]
                            plant.RegisterCollisionGeometry(
                                body, RigidTransform(c), Sphere(rs),
                                f"{name}_foot_{sx:+d}{sy:+d}",
                                _piece_props(False, ls.friction, 0, size))
                info.free_pieces.append(FreePiece(name, size, X_WP, mass, i))


def _piece_size(f, rng):
    """Box edges, the smallest vertical (lying on its largest face)."""
    if isinstance(f, Debris) and f.shape == "board":
        size = np.array(f.board_size, dtype=float)
    elif isinstance(f, Debris):
        size = rng.uniform(f.stone_size_min, f.stone_size_max, 3)
    else:
        size = rng.uniform(f.size_min, f.size_max, 3)
    size = np.sort(size)[::-1]
    return np.array([size[0], size[1], size[2]])


def _boxes_height(boxes, floor=None):
    """Height function: top of the highest box containing (x, y), else the
    ``floor`` height (default 0)."""
    floor = floor or _flat(0.0)

    def height_at(x, y):
        z = floor(x, y)
        for X, size in boxes:
            p = X.inverse() @ np.array([x, y, 0.0])
            if abs(p[0]) <= 0.5 * size[0] and abs(p[1]) <= 0.5 * size[1]:
                z = max(z, X.translation()[2] + 0.5 * size[2])
        return z
    return height_at


def slope_rotation(config: Slope):
    """R_WD: world-from-deck rotation (deck z = surface normal, x uphill)."""
    from pydrake.math import RotationMatrix

    return (RotationMatrix.MakeZRotation(math.radians(config.heading_deg))
            @ RotationMatrix.MakeYRotation(-math.radians(config.angle_deg)))


def config_fields(config) -> list[str]:
    """Field names of a terrain config (for docs and tests)."""
    return [f.name for f in dataclasses.fields(config)]
