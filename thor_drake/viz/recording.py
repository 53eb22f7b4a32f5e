"""Meshcat recordings: a camera that follows THOR, the push arrow, a clean
ground.

``thor-drake run SCENARIO --record OUT.html`` writes a standalone HTML page
(``Meshcat.StaticHtml``) that replays the run.  Besides the geometry that
``MeshcatVisualizer`` draws, the page gets:

- a three-quarter front view of THOR (:data:`CAMERA_OFFSET_M` from the
  pelvis, looking at the pelvis) that follows the pelvis
  (:class:`FollowCamera`);
- an arrow at the pushed body while a ``push`` acts (:class:`PushArrow`);
- no ``/Grid`` and ``/Axes``: the grid lies in the plane of the ground
  visual's top face (z = 0), where it z-fights with it, and its lines
  alias into dark stripes towards the horizon (:func:`prepare_scene`).
  The ground visual alone (a plain 20 m box) draws cleanly.

How the camera follows.  A Meshcat animation can key transforms and
properties, but not the orbit controls' target, and the viewer re-aims the
camera at that target on every render; keying the camera alone would move
it while it kept looking at the starting point.  So the recording keys the
translation of the empty node :data:`FOLLOW_PATH` (the pelvis displacement
since t = 0), and :func:`static_html` adds a few lines of script to the page
that, before each render, move both the camera and its orbit target by the
change of that translation.  Orbiting and zooming by hand keep working,
during playback too.

The systems read the plant state (the station's ``plant_state_true``
output, a cheat port: fine for visualization, never for control).
"""

import numpy as np
from pydrake.geometry import Cylinder, MeshcatCone, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from thor_drake import conventions as cv

#: Camera position relative to the pelvis [m], world axes (x forward, y
#: left): in front of THOR, to its right and a little above the pelvis, so
#: that the whole robot (1.8 m) fills about half of Meshcat's 75 deg
#: vertical field of view.
CAMERA_OFFSET_M = (2.0, -1.6, 0.5)
#: The empty Meshcat node whose keyed translation the camera follows.
FOLLOW_PATH = "/Cameras/follow"
#: Meshcat path of the push arrow.
PUSH_PATH = "/drake/push_arrow"
#: Push arrow length per newton [m/N] (200 N: 0.4 m), and its bounds [m].
PUSH_ARROW_M_PER_N = 0.002
PUSH_ARROW_LENGTH_M = (0.15, 1.2)
#: Push arrow colour (orange, apart from the contact forces' green).
PUSH_ARROW_RGBA = Rgba(1.0, 0.45, 0.0, 1.0)

#: Script appended to the recording: on each render, move the camera
#: and its orbit target by the change of the node FOLLOW_PATH's position.
#: (The camera sits under /Cameras/default, which SetCameraPose leaves at
#: the identity, so camera and target coordinates are the same.)
FOLLOW_SCRIPT = """<script>
// The default camera follows the translation keyed on %(path)s.
(function () {
  var THREE = MeshCat.THREE;
  var applied = new THREE.Vector3();
  var now = new THREE.Vector3();
  var node = viewer.scene_tree.find(%(path_list)s).object;
  viewer.render_callback = function () {
    node.updateWorldMatrix(true, false);
    node.getWorldPosition(now);
    if (now.equals(applied)) {
      return;
    }
    var step = now.clone().sub(applied);
    viewer.camera.position.add(step);
    viewer.controls.target.add(step);
    applied.copy(now);
  };
})();
</script>
"""


def prepare_scene(meshcat):
    """Hides Meshcat's default grid and axes (see the module docstring)."""
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)


def static_html(meshcat) -> str:
    """The standalone page of a published recording, camera following.

    Call after ``StopRecording()`` and ``PublishRecording()``.  The page's
    own (unanimated) state of :data:`FOLLOW_PATH` is reset to zero so that
    the camera starts where :class:`FollowCamera` placed it.
    """
    meshcat.SetTransform(FOLLOW_PATH, RigidTransform())
    html = meshcat.StaticHtml()
    parts = [p for p in FOLLOW_PATH.split("/") if p]
    script = FOLLOW_SCRIPT % {
        "path": FOLLOW_PATH,
        "path_list": "[" + ", ".join(f'"{p}"' for p in parts) + "]"}
    head, sep, tail = html.rpartition("</body>")
    if not sep:
        raise RuntimeError("Meshcat.StaticHtml() has no </body>")
    return head + script + sep + tail


class _PlantPoses:
    """World poses of plant bodies from a full plant state vector.

    Holds a scratch plant context used only as a per-call cache: every call
    overwrites all its positions.
    """

    def __init__(self, plant):
        from thor_drake.station import quiet_drake_warnings

        self._plant = plant
        with quiet_drake_warnings():
            self._context = plant.CreateDefaultContext()

    def pose(self, x, body) -> RigidTransform:
        self._plant.SetPositions(
            self._context, np.asarray(x)[:self._plant.num_positions()])
        return self._plant.EvalBodyPoseInWorld(self._context, body)


class FollowCamera(LeafSystem):
    """Places Meshcat's camera at THOR and keys it to follow the pelvis.

    At initialization the camera is put at ``pelvis + offset_m`` looking at
    the pelvis.  Every ``period_s`` the pelvis displacement since then is
    written to :data:`FOLLOW_PATH` (recorded at the context time when
    Meshcat is recording).

    .. pydrake_system::

        name: FollowCamera
        input_ports:
        - plant_state
    """

    def __init__(self, *, plant, meshcat, period_s, robot_instance=None,
                 offset_m=CAMERA_OFFSET_M):
        super().__init__()
        self._meshcat = meshcat
        self._offset = np.asarray(offset_m, dtype=float)
        self._poses = _PlantPoses(plant)
        self._pelvis = (plant.GetBodyByName(cv.PELVIS_BODY, robot_instance)
                        if robot_instance is not None
                        else plant.GetBodyByName(cv.PELVIS_BODY))
        self._start = None
        self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._publish)

    def _pelvis_position(self, context):
        x = self.get_input_port().Eval(context)
        return self._poses.pose(x, self._pelvis).translation()

    def _initialize(self, context):
        # The start is where the camera was placed: per-simulation setup
        # of the (external) Meshcat scene, not state of the system.
        self._start = self._pelvis_position(context).copy()
        self._meshcat.SetCameraPose(self._start + self._offset, self._start)
        self._meshcat.SetTransform(FOLLOW_PATH, RigidTransform(),
                                   context.get_time())

    def _publish(self, context):
        if self._start is None:
            self._initialize(context)
        shift = self._pelvis_position(context) - self._start
        self._meshcat.SetTransform(FOLLOW_PATH, RigidTransform(shift),
                                   context.get_time())


class PushArrow(LeafSystem):
    """Draws the scenario's push as an arrow at the body while it acts.

    The arrow points along the (world-frame) force, its tip at the
    application point ``point_m`` (body frame; the body origin if the push
    has none), and is visible only in ``[time_s, time_s + duration_s)``,
    the window in which the station applies the force.

    .. pydrake_system::

        name: PushArrow
        input_ports:
        - plant_state
    """

    def __init__(self, *, plant, meshcat, push, period_s,
                 robot_instance=None):
        super().__init__()
        self._meshcat = meshcat
        self._poses = _PlantPoses(plant)
        self._body = (plant.GetBodyByName(push.body, robot_instance)
                      if robot_instance is not None
                      else plant.GetBodyByName(push.body))
        from thor_drake.scenario import push_point

        self._point = np.asarray(push_point(push), dtype=float)
        self._t0 = push.time_s
        self._t1 = push.time_s + push.duration_s
        force = np.asarray(push.force_n, dtype=float)
        magnitude = float(np.linalg.norm(force))
        self._direction = force / magnitude if magnitude > 0 else None
        self._length = float(np.clip(magnitude * PUSH_ARROW_M_PER_N,
                                     *PUSH_ARROW_LENGTH_M))
        self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._publish)

    def _initialize(self, context):
        # Arrow frame A: origin at the tip, +z along the force.
        head = 0.25 * self._length
        radius = 0.02
        self._meshcat.SetObject(f"{PUSH_PATH}/head",
                                MeshcatCone(head, 2 * radius, 2 * radius),
                                PUSH_ARROW_RGBA)
        self._meshcat.SetTransform(
            f"{PUSH_PATH}/head", RigidTransform(RotationMatrix.MakeXRotation(
                np.pi), [0.0, 0.0, 0.0]))
        self._meshcat.SetObject(f"{PUSH_PATH}/shaft",
                                Cylinder(radius, self._length - head),
                                PUSH_ARROW_RGBA)
        self._meshcat.SetTransform(
            f"{PUSH_PATH}/shaft",
            RigidTransform([0.0, 0.0, -head - 0.5 * (self._length - head)]))
        self._publish(context)

    def _publish(self, context):
        t = context.get_time()
        on = self._direction is not None and self._t0 <= t < self._t1
        if on:
            x = self.get_input_port().Eval(context)
            X_WB = self._poses.pose(x, self._body)
            R_WA = RotationMatrix.MakeFromOneVector(self._direction, 2)
            self._meshcat.SetTransform(
                PUSH_PATH, RigidTransform(R_WA, X_WB @ self._point), t)
        self._meshcat.SetProperty(PUSH_PATH, "visible", on, t)
