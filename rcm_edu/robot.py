"""The robot description (URDF), generated from :class:`~rcm_edu.params.RCMParams`.

One source of numbers: the kinematic chain (``l1``, the camera offsets ``a`` and ``b``, the joint
limits) comes from ``RCMParams``; this module adds only what kinematics does not need, the
shapes, masses and actuator limits below. The chain reproduces :func:`rcm_edu.fk` exactly:

======================  =========================================================================
joint (motor)           transform from the parent link frame to the child link frame
======================  =========================================================================
``theta1`` (A, yaw)     ``W_A T = Rz(theta1)`` at the world origin
``theta2`` (B, pitch)   ``A_B T = Trans(0, 0, l1) Rx(-90 deg) Rz(theta2)``: B pivots at the remote centre
``d`` (C, insertion)    ``B_C T = Ry(-90 deg) Trans(0, 0, d)``: the tip d along B's -x, C's z along the needle
``tip`` (fixed)         identity: the tip frame is frame C
``camera`` (fixed)      ``C_cam T = Trans(0, -b, -a)``: the optical frame (x right, y down, z along the needle)
======================  =========================================================================

No pybullet here: :mod:`rcm_edu.sim` loads the text. Introduced in ``notebooks/03_camera.ipynb``.
"""

from __future__ import annotations

import math

from .params import JOINT_NAMES, MOTORS, RCMParams
from .validation import default

#: Link names in chain order; PyBullet's link index of each is its position minus one (base = -1).
LINK_NAMES = ("base", "yaw_link", "pitch_link", "needle", "tip", "camera")
# The URDF names its three actuated joints params.JOINT_NAMES, in the order of q = (theta1, theta2, d).

#: Needle radius (m): a 2 mm rod. Its length is the stroke plus :data:`NEEDLE_BEHIND_CENTRE`.
NEEDLE_RADIUS = 0.001
#: How far the needle still reaches behind the remote centre at full insertion (m).
NEEDLE_BEHIND_CENTRE = 0.05
#: Actuator limits for the physics engine: (effort in N.m or N, speed in rad/s or m/s) per joint,
#: from the motors of :data:`rcm_edu.params.MOTORS` (their source is stated there).
ACTUATOR_LIMITS = {name: (m.effort_limit, m.velocity_limit) for name, m in zip(JOINT_NAMES, MOTORS, strict=True)}
#: Link masses, kg.
MASSES = {"base": 1.0, "yaw_link": 0.4, "pitch_link": 0.2, "needle": 0.01, "tip": 0.001, "camera": 0.02}

_COLOURS = {
    "aluminium": (0.75, 0.75, 0.78, 1.0),
    "dark": (0.20, 0.20, 0.22, 1.0),
    "steel": (0.60, 0.62, 0.66, 1.0),
    "tip": (0.90, 0.10, 0.10, 1.0),
}


def _f(x: float) -> str:
    return f"{x:.17g}"


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _cylinder_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    """Principal inertia (kg m^2) of a solid cylinder along its z axis."""
    side = m * (3 * r * r + h * h) / 12
    return side, side, m * r * r / 2


def _box_inertia(m: float, half: tuple[float, float, float]) -> tuple[float, float, float]:
    x, y, z = (2 * h for h in half)
    return m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12


def _shape(kind: str, xyz, rpy, geometry: str, material: str | None = None) -> str:
    mat = f'\n      <material name="{material}"/>' if material else ""
    return (
        f'    <{kind}>\n      <origin xyz="{_vec(*xyz)}" rpy="{_vec(*rpy)}"/>\n'
        f"      <geometry>{geometry}</geometry>{mat}\n    </{kind}>\n"
    )


def _link(name: str, shapes: list[tuple], inertia_at, inertia: tuple[float, float, float]) -> str:
    """A link with visual and collision ``shapes`` ((xyz, rpy, geometry, material) each)."""
    body = "".join(
        _shape("visual", xyz, rpy, geometry, material) + _shape("collision", xyz, rpy, geometry)
        for xyz, rpy, geometry, material in shapes
    )
    ixx, iyy, izz = inertia
    return (
        f'  <link name="{name}">\n'
        f'    <inertial>\n      <origin xyz="{_vec(*inertia_at)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(MASSES[name])}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
        f"    </inertial>\n{body}  </link>\n"
    )


def _joint(name: str, kind: str, parent: str, child: str, xyz, rpy, limits=None) -> str:
    text = (
        f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="{_vec(*xyz)}" rpy="{_vec(*rpy)}"/>\n'
    )
    if limits is not None:
        effort, velocity = ACTUATOR_LIMITS[name]
        text += (
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(limits[0])}" upper="{_f(limits[1])}" effort="{_f(effort)}" '
            f'velocity="{_f(velocity)}"/>\n'
        )
    return text + "  </joint>\n"


def _cylinder(r: float, h: float) -> str:
    return f'<cylinder radius="{_f(r)}" length="{_f(h)}"/>'


def _box(half) -> str:
    return f'<box size="{_vec(*(2 * h for h in half))}"/>'


def urdf(params: RCMParams | None = None) -> str:
    """The URDF text of the RRP needle robot with its eye-in-hand camera.

    Link frames (URDF link origins): ``yaw_link`` = ``W_A T``, ``pitch_link`` = ``W_B T``,
    ``needle`` and ``tip`` = ``W_C T = fk(q)``, ``camera`` = ``fk(q) . C_cam T``. The camera
    housing lies behind the optical centre (z < 0 in the optical frame), so the camera never
    sees it; it does see the needle in the lower part of its image.

    >>> text = urdf()
    >>> text.count("<link "), text.count('type="revolute"'), text.count('type="prismatic"')
    (6, 2, 1)
    """
    p = default(params, RCMParams, "params", "urdf")
    half_pi = math.pi / 2
    post_bottom, post_top = 0.02, p.l1 - 0.025
    post_h = post_top - post_bottom
    needle_len = p.d_limits[1] + NEEDLE_BEHIND_CENTRE
    sleeve_len = 0.08
    housing = (0.012, 0.009, 0.010)
    housing_at = (0.0, 0.0, -0.012)
    bracket = (0.003, max(p.b / 2, 0.003), 0.003)
    bracket_at = (0.0, p.b / 2, housing_at[2])
    links = [
        # The base's inertial frame stays at the world origin: PyBullet takes a fixed base's
        # centre of mass as the base frame (calculateInverseKinematics missed by 10 mm otherwise).
        _link("base", [((0, 0, 0.01), (0, 0, 0), _cylinder(0.05, 0.02), "aluminium")],
              (0, 0, 0), _cylinder_inertia(MASSES["base"], 0.05, 0.02)),
        _link("yaw_link", [((0, 0, (post_bottom + post_top) / 2), (0, 0, 0), _cylinder(0.015, post_h), "aluminium")],
              (0, 0, (post_bottom + post_top) / 2), _cylinder_inertia(MASSES["yaw_link"], 0.015, post_h)),
        # The hub turns about the pitch axis (B's z) at the remote centre; the needle guide
        # sleeve points away from the tip (B's +x).
        _link("pitch_link", [
            ((0, 0, 0), (0, 0, 0), _cylinder(0.02, 0.03), "dark"),
            ((sleeve_len / 2, 0, 0), (0, half_pi, 0), _cylinder(0.006, sleeve_len), "dark"),
        ], (0, 0, 0), _cylinder_inertia(MASSES["pitch_link"], 0.02, 0.03)),
        # Frame C is at the tip; the needle runs back along C's -z through the remote centre.
        _link("needle", [((0, 0, -needle_len / 2), (0, 0, 0), _cylinder(NEEDLE_RADIUS, needle_len), "steel")],
              (0, 0, -needle_len / 2), _cylinder_inertia(MASSES["needle"], NEEDLE_RADIUS, needle_len)),
        _link("tip", [((0, 0, 0), (0, 0, 0), f'<sphere radius="{_f(1.5 * NEEDLE_RADIUS)}"/>', "tip")],
              (0, 0, 0), (1e-9, 1e-9, 1e-9)),
        _link("camera", [
            (housing_at, (0, 0, 0), _box(housing), "dark"),
            (bracket_at, (0, 0, 0), _box(bracket), "dark"),
        ], housing_at, _box_inertia(MASSES["camera"], housing)),
    ]
    joints = [
        _joint("theta1", "revolute", "base", "yaw_link", (0, 0, 0), (0, 0, 0), p.theta1_limits),
        _joint("theta2", "revolute", "yaw_link", "pitch_link", (0, 0, p.l1), (-half_pi, 0, 0), p.theta2_limits),
        _joint("d", "prismatic", "pitch_link", "needle", (0, 0, 0), (0, -half_pi, 0), p.d_limits),
        _joint("tip_joint", "fixed", "needle", "tip", (0, 0, 0), (0, 0, 0)),
        _joint("camera_joint", "fixed", "needle", "camera", (0, -p.b, -p.a), (0, 0, 0)),
    ]
    materials = "".join(
        f'  <material name="{name}">\n    <color rgba="{_vec(*rgba)}"/>\n  </material>\n'
        for name, rgba in _COLOURS.items()
    )
    return f'<?xml version="1.0"?>\n<robot name="rcm_needle">\n{materials}{"".join(links)}{"".join(joints)}</robot>\n'
