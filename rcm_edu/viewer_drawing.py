"""The robot and its scene as meshcat commands: what :class:`rcm_edu.viz.Viewer` draws, and where its parts move.

:func:`draw_scene` draws the RCM robot (base, yaw link, the double-parallelogram linkage of
:mod:`rcm_edu.linkage`, needle and tip), the remote centre as a red point, the world, tip and camera frames as
triads, the camera's frustum, the table and targets of a :class:`rcm_edu.scene.Scene` (the same geometry
PyBullet builds its world from) and a hidden marker for a clicked point, through a
:class:`meshcat.Visualizer` (whichever transport it sends to). :func:`moving_transforms` gives the world
transform of every part that moves at a pose, which the viewer sends at each ``show``. World frame {W}, metres.
The sizes and colours below are only the look: the geometry is in :class:`rcm_edu.params.RCMParams`.

The mechanism drawn is the parallelogram linkage; the mechanism simulated (PyBullet) and solved
(:mod:`rcm_edu.kinematics`) is the equivalent RRP chain. Both put the needle on the same line through the
remote centre.
"""

from __future__ import annotations

import warnings

import numpy as np

with warnings.catch_warnings():
    # meshcat 0.3.2 imports zmq.eventloop.ioloop, which pyzmq >= 17 deprecates (harmless).
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    import meshcat.geometry as g

from .camera import PinholeCamera
from .kinematics import camera_pose, fk
from .linkage import linkage_pose
from .params import RCMParams
from .scene import Box, Scene

#: Root of everything this module draws in the meshcat tree.
ROOT = "/rcm_edu"

# Drawing sizes (m) and colours (RGBA, 0..1). Only the look: the geometry is in RCMParams.
BAR = 0.012  # link bars: height in the plane of motion
BAR_THICKNESS = 0.006  # link bars: thickness along the pin axis
LAYER = 0.012  # the two layers of links sit this far either side of the needle's plane
PIN_RADIUS = 0.005
NEEDLE_RADIUS = 0.0015
TIP_RADIUS = 0.003
REMOTE_CENTRE_RADIUS = 0.006
MARKER_RADIUS = 0.005
TRIAD_SCALE = 0.04
LINK_RGBA = (0.72, 0.74, 0.78, 1.0)
HOLDER_RGBA = (0.25, 0.30, 0.40, 1.0)
MOTOR_RGBA = (0.18, 0.18, 0.20, 1.0)
NEEDLE_RGBA = (0.88, 0.88, 0.90, 1.0)
TIP_RGBA = (0.10, 0.10, 0.10, 1.0)
REMOTE_CENTRE_RGBA = (1.0, 0.0, 0.0, 1.0)
MARKER_RGBA = (1.0, 0.55, 0.0, 1.0)
TRAIL_RGBA = (0.0, 0.45, 1.0, 1.0)
FRUSTUM_RGBA = (0.95, 0.95, 0.30, 1.0)


def frustum_corners(camera: PinholeCamera, depth: float) -> np.ndarray:
    """The four corners of the image at ``depth`` (m) in the camera's optical frame, shape (4, 3).

    The image's outer edges are the pixel borders ``u = -0.5`` and ``u = width - 0.5`` (OpenCV
    convention: integer pixels are centres), likewise for v; corners in the order top-left,
    top-right, bottom-right, bottom-left.

    >>> frustum_corners(PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5), 1.0)[0].round(4)
    array([-0.64, -0.48,  1.  ])
    """
    u = np.array([-0.5, camera.width - 0.5, camera.width - 0.5, -0.5])
    v = np.array([-0.5, -0.5, camera.height - 0.5, camera.height - 0.5])
    return camera.pixel_to_camera(u, v, np.full(4, float(depth)))


def _frame_along(p0, p1, y_axis) -> np.ndarray:
    """A frame at ``p0`` with x along ``p1 - p0`` and y along ``y_axis`` (perpendicular to it)."""
    x = (p1 - p0) / np.linalg.norm(p1 - p0)
    y = np.asarray(y_axis, dtype=float)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, np.cross(x, y), p0
    return T


def translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


#: Cylinders (three.js) have their axis along y; this turns it onto z.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def _material(rgba, basic: bool = False):
    r, gr, b, a = rgba
    colour = (int(round(r * 255)) << 16) + (int(round(gr * 255)) << 8) + int(round(b * 255))
    kind = g.MeshBasicMaterial if basic else g.MeshLambertMaterial
    return kind(color=colour, opacity=a)


def _colour(rgba) -> int:
    return _material(rgba).color


# Links of the parallelogram: name, from pivot, to pivot, pins at these fractions, layer side.
LINKS = (
    ("crank", "motor_pivot", "crank_pin", (0.0, 1.0), +1),
    ("rocker", "base_pin", "rocker_pin", (0.0, 0.5, 1.0), +1),
    ("upper_link", "crank_pin", "holder_front", (0.0, 0.5, 1.0), -1),
    ("coupler", "rocker_pin", "holder_back", (0.0, 1.0), -1),
    ("holder", "holder_back", "holder_front", (), 0),
)


def moving_transforms(q: np.ndarray, params: RCMParams) -> dict[str, np.ndarray]:
    """World transforms of every moving node at pose ``q`` (keys: meshcat paths under :data:`ROOT`)."""
    theta1, _, d = q
    c1, s1 = np.cos(theta1), np.sin(theta1)
    yaw = np.eye(4)
    yaw[:2, :2] = [[c1, -s1], [s1, c1]]
    pitch_axis = yaw[:3, 1]
    pose = linkage_pose(q, params)
    out = {"yaw_link": yaw}
    for name, start, end, _, _ in LINKS:
        out[f"linkage/{name}"] = _frame_along(getattr(pose, start), getattr(pose, end), pitch_axis)
    T_tip = fk(q, params)
    out["needle"] = T_tip
    # The insertion rod runs from the holder's front pin E to the tip: length c + d.
    length = params.link_lengths[1] + d
    shaft = np.diag([1.0, length, 1.0, 1.0])  # the unit cylinder, stretched along its axis (y)
    out["needle/shaft"] = translation([0.0, 0.0, -length / 2]) @ _Y_TO_Z @ shaft
    out["camera"] = camera_pose(q, params)
    return {f"{ROOT}/{path}": T for path, T in out.items()}


def draw_shape(node, shape) -> None:
    """A :class:`rcm_edu.scene.Box` or ``Sphere`` at meshcat node ``node``, where the scene puts it."""
    if isinstance(shape, Box):
        node.set_object(g.Box([2 * h for h in shape.half_extents]), _material(shape.rgba))
        node.set_transform(shape.pose)
    else:
        node.set_object(g.Sphere(shape.radius), _material(shape.rgba))
        node.set_transform(translation(shape.center))


def draw_scene(vis, params: RCMParams, scene: Scene, camera: PinholeCamera, frustum_depth: float) -> None:
    """Clear :data:`ROOT` and draw the robot (at rest: :func:`moving_transforms` puts it at a pose), the scene's
    table and targets, the remote centre, the hidden marker, the frames and the camera's frustum to
    ``frustum_depth`` (m), through the meshcat visualizer ``vis``; set meshcat's own camera."""
    p = params
    crank = p.link_lengths[1]
    vis[ROOT].delete()
    vis["/Grid"].set_property("visible", False)  # it would cut through the table top (z = 0)
    vis["/Axes"].set_property("visible", False)  # our world triad replaces it
    # meshcat's camera orbits meshcat's origin. Our world hangs below it by the remote centre
    # (ROOT's transform), so the view orbits the remote centre; the camera looks at it from
    # the front left, above the table (its frame "rotated" is y up: (x, z, -y) of ours).
    vis[ROOT].set_transform(translation(-p.remote_centre))
    vis["/Cameras/default/rotated/<object>"].set_property("fov", 40)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [0.75, 0.40, 1.40])

    vis[f"{ROOT}/world_frame"].set_object(g.triad(2 * TRIAD_SCALE))
    draw_shape(vis[f"{ROOT}/table"], scene.table)
    for t in scene.targets:
        draw_shape(vis[f"{ROOT}/targets/{path_name(t.name)}"], t)
    vis[f"{ROOT}/remote_centre"].set_object(g.Sphere(REMOTE_CENTRE_RADIUS),
                                             _material(REMOTE_CENTRE_RGBA, basic=True))
    vis[f"{ROOT}/remote_centre"].set_transform(translation(p.remote_centre))
    marker = vis[f"{ROOT}/marker"]
    marker.set_object(g.Sphere(MARKER_RADIUS), _material(MARKER_RGBA, basic=True))
    marker.set_property("visible", False)

    # Base (fixed): a mount above the robot holding motor A on the yaw axis (world z).
    hub = p.l1 + 2 * crank + 0.05  # above the holder's highest point (2c above the centre)
    base = vis[f"{ROOT}/base"]
    base["motor_a"].set_object(g.Cylinder(0.05, 0.03), _material(MOTOR_RGBA))
    base["motor_a"].set_transform(translation([0, 0, hub + 0.035]) @ _Y_TO_Z)
    base["post"].set_object(g.Cylinder(0.08, 0.012), _material(LINK_RGBA))
    base["post"].set_transform(translation([0, 0, hub + 0.10]) @ _Y_TO_Z)
    base["mount"].set_object(g.Box([0.16, 0.16, 0.01]), _material(MOTOR_RGBA))
    base["mount"].set_transform(translation([0, 0, hub + 0.145]))

    # Yaw link (turns with theta1): hub, an arm beside the linkage down to motor B's pivot A,
    # and the base link A-D. Drawn in frame A (theta1 = 0), moved by its transform.
    rest = linkage_pose([0.0, p.home[1], 0.0], p)
    a, d = rest.motor_pivot, rest.base_pin
    side = np.array([0.0, 3 * LAYER, 0.0])
    yaw = vis[f"{ROOT}/yaw_link"]
    yaw["hub"].set_object(g.Cylinder(0.02, 0.025), _material(LINK_RGBA))
    yaw["hub"].set_transform(translation([0, 0, hub]) @ _Y_TO_Z)
    flange = np.array([0.0, 0.0, hub - 0.01]) + side
    _draw_bar(yaw["arm"], flange, a + side, [0, 1, 0], LINK_RGBA, pins=())
    _draw_bar(yaw["base_link"], a + side, d + side, [0, 1, 0], LINK_RGBA, pins=(0.0, 1.0))
    yaw["motor_b"].set_object(g.Cylinder(0.03, 0.022), _material(MOTOR_RGBA))
    yaw["motor_b"].set_transform(translation(a + 1.9 * side))

    # Linkage: each link's node sits at its first pivot, x along the link, y along the pins.
    for name, start, end, pins, layer in LINKS:
        length = float(np.linalg.norm(getattr(rest, end) - getattr(rest, start)))
        node = vis[f"{ROOT}/linkage/{name}"]
        if name == "holder":
            node["body"].set_object(g.Box([length, 0.016, 0.016]), _material(HOLDER_RGBA))
            node["body"].set_transform(translation([length / 2, 0, 0]))
            continue
        node["bar"].set_object(g.Box([length, BAR_THICKNESS, BAR]), _material(LINK_RGBA))
        node["bar"].set_transform(translation([length / 2, layer * LAYER, 0]))
        for i, f in enumerate(pins):
            node[f"pin{i}"].set_object(g.Cylinder(2.2 * LAYER, PIN_RADIUS), _material(MOTOR_RGBA))
            node[f"pin{i}"].set_transform(translation([f * length, 0, 0]))

    # Needle (frame C at the tip, z along the needle), its tip and frame.
    needle = vis[f"{ROOT}/needle"]
    needle["shaft"].set_object(g.Cylinder(1.0, NEEDLE_RADIUS), _material(NEEDLE_RGBA))
    needle["tip"].set_object(g.Sphere(TIP_RADIUS), _material(TIP_RGBA))
    needle["tip_frame"].set_object(g.triad(TRIAD_SCALE))

    # Camera (its optical frame: x right, y down, z along the needle) and frustum.
    cam = vis[f"{ROOT}/camera"]
    cam["camera_frame"].set_object(g.triad(TRIAD_SCALE))
    cam["body"].set_object(g.Box([0.02, 0.015, 0.015]), _material(MOTOR_RGBA))
    cam["body"].set_transform(translation([0, 0, -0.0075]))
    corners = frustum_corners(camera, frustum_depth)
    segments = [np.zeros(3), corners[0], np.zeros(3), corners[1], np.zeros(3), corners[2],
                np.zeros(3), corners[3], *(x for i in range(4) for x in (corners[i], corners[(i + 1) % 4]))]
    cam["frustum"].set_object(g.LineSegments(g.PointsGeometry(np.array(segments, dtype=np.float32).T),
                                             g.LineBasicMaterial(color=_colour(FRUSTUM_RGBA))))


def trail_object(tips) -> g.Line:
    """The trail through the tip positions ``tips`` (N, 3), world frame, m, as a meshcat line."""
    points = np.array(tips, dtype=np.float32).T
    return g.Line(g.PointsGeometry(points), g.LineBasicMaterial(color=_colour(TRAIL_RGBA), linewidth=2))


def _draw_bar(node, p0, p1, y_axis, rgba, pins) -> None:
    """A bar from ``p0`` to ``p1`` (in the node's parent frame), pins at fractions of its length."""
    length = float(np.linalg.norm(np.asarray(p1) - p0))
    node.set_transform(_frame_along(np.asarray(p0, float), np.asarray(p1, float), y_axis))
    node["bar"].set_object(g.Box([length, BAR_THICKNESS, BAR]), _material(rgba))
    node["bar"].set_transform(translation([length / 2, 0, 0]))
    for i, f in enumerate(pins):
        node[f"pin{i}"].set_object(g.Cylinder(2 * LAYER, PIN_RADIUS), _material(MOTOR_RGBA))
        node[f"pin{i}"].set_transform(translation([f * length, -LAYER, 0]))


def animate_transform(frame, T: np.ndarray) -> None:
    """Key ``T`` (rotation, translation and a scale along the columns) into an animation frame."""
    scale = np.linalg.norm(T[:3, :3], axis=0)
    rigid = T.copy()
    rigid[:3, :3] = T[:3, :3] / scale
    frame.set_transform(rigid)
    frame.set_property("scale", "vector3", [float(s) for s in scale])


def path_name(name: str) -> str:
    """A scene name as a meshcat path element ("red box" -> "red_box")."""
    return "".join(ch if ch.isalnum() else "_" for ch in name)
