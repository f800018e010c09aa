"""The numbers that describe the robot and its camera, each defined once: geometry, joint limits, link masses,
motors, camera.

Units are SI (m, rad, kg, N m). The world frame {W} has its origin on the table top, directly
below the remote centre, z up; the remote centre is at ``(0, 0, l1)``.

Other numbers live with what they describe, once each: the table and the targets, the world rather than
the robot, in :mod:`rcm_edu.scene`; the shapes of the links, which only the URDF uses, in
:mod:`rcm_edu.robot`; the viewer's drawing sizes in :mod:`rcm_edu.viewer_drawing`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .errors import InputError, InputTypeError, JointLimitError
from .validation import as_vectors, check_clip_planes, check_image_size, describe, first_bad, is_real, real, real_range

JOINT_NAMES = ("theta1", "theta2", "d")
JOINT_UNITS = ("rad", "rad", "m")
#: Link masses, kg, by URDF link name (:data:`rcm_edu.robot.LINK_NAMES`): what the physics engine moves and the
#: gain design weighs (notebook 05). The kinematics needs none of them. Read-only.
MASSES = MappingProxyType(
    {"base": 1.0, "yaw_link": 0.4, "pitch_link": 0.2, "needle": 0.01, "tip": 0.001, "camera": 0.02}
)


@dataclass(frozen=True)
class RCMParams:
    """Geometry and joint limits of the RRP remote-centre-of-motion needle robot.

    Attributes
    ----------
    l1 : float
        Height of the remote centre above the world origin (the table top), m.
    a : float
        Distance from the camera back to the tip along the needle, m (``C_cam T``).
    b : float
        Offset of the camera from the needle axis along frame C's -y, m (``C_cam T``).
    theta1_limits : (float, float)
        Motor A (yaw about world z), rad. The full turn: atan2's range.
    theta2_limits : (float, float)
        Motor B (pitch about the horizontal axis through the remote centre), rad.
        ``theta2 = 0`` points the needle horizontally, ``-pi/2`` straight down (the
        singular pose, included as the lower limit); the upper limit keeps the needle at
        least 10 degrees below the horizontal.
    d_limits : (float, float)
        Motor C insertion, the distance from the remote centre to the tip, m. The lower
        limit keeps the tip away from the remote centre, where ``det J = 0``.
    link_lengths : (float, float)
        The parallelogram linkage drawn by the viewer (upper link, crank), m. PyBullet
        simulates the equivalent RRP chain; only the 3-D drawing uses these.
    home : (float, float, float)
        The home pose ``q``: the needle tilted 60 degrees down toward the table.

    Examples
    --------
    >>> p = RCMParams()
    >>> p.l1, p.home
    (0.3, (0.0, -1.0471975511965976, 0.2))
    """

    l1: float = 0.30
    a: float = 0.10
    b: float = 0.02
    theta1_limits: tuple[float, float] = (-math.pi, math.pi)
    theta2_limits: tuple[float, float] = (-math.pi / 2, math.radians(-10.0))
    d_limits: tuple[float, float] = (0.05, 0.45)
    link_lengths: tuple[float, float] = (0.20, 0.12)
    home: tuple[float, float, float] = (0.0, -math.pi / 3, 0.20)

    def __post_init__(self):
        for name in ("l1", "a", "b"):
            real(getattr(self, name), name, "RCMParams", low=0.0, unit="m")
        for name in ("theta1_limits", "theta2_limits", "d_limits"):
            real_range(getattr(self, name), name, "RCMParams")
        if self.d_limits[0] <= 0:
            raise InputError(f"RCMParams.d_limits[0] must be > 0 m (d = 0 is singular), got {self.d_limits[0]!r}")
        if not (-math.pi / 2 <= self.theta2_limits[0] and self.theta2_limits[1] <= math.pi / 2):
            raise InputError(
                f"RCMParams.theta2_limits must lie within [-pi/2, pi/2] (the cos(theta2) >= 0 branch), "
                f"got {self.theta2_limits!r}"
            )
        lengths = self.link_lengths
        if isinstance(lengths, (str, bytes)) or not hasattr(lengths, "__len__"):
            raise InputTypeError(f"RCMParams: link_lengths must be a pair of lengths (m), got {describe(lengths)}")
        if not (len(lengths) == 2 and all(is_real(x) and math.isfinite(x) and x > 0 for x in lengths)):
            raise InputError(f"RCMParams.link_lengths must be two finite lengths > 0 m, got {lengths!r}")
        try:
            self.check_q(self.home, name="home")
        except (InputError, JointLimitError) as exc:
            raise type(exc)(f"RCMParams.home: {exc}") from None

    @property
    def remote_centre(self) -> np.ndarray:
        """The remote centre of motion in the world frame, m: ``(0, 0, l1)``."""
        return np.array([0.0, 0.0, self.l1])

    @property
    def limits(self) -> np.ndarray:
        """Joint limits as a (3, 2) array of (low, high) rows for (theta1, theta2, d)."""
        return np.array([self.theta1_limits, self.theta2_limits, self.d_limits], dtype=float)

    def check_q(self, q, tol: float = 1e-9, name: str = "q") -> np.ndarray:
        """Return ``q`` as a float array (..., 3), or raise if it is not a valid pose.

        Raises :class:`InputError` for NaN, infinity or a wrong shape and
        :class:`JointLimitError` (saying which joint, and by how much) outside the limits.
        ``name`` is what the messages call ``q``.

        >>> RCMParams().check_q([0.0, -0.5, 0.6])
        Traceback (most recent call last):
        ...
        rcm_edu.errors.JointLimitError: d = 0.6000 m is outside [0.0500, 0.4500] m by 0.15 m
        >>> RCMParams().check_q([0.0, -math.pi / 2 - 1.2e-6, 0.2])
        Traceback (most recent call last):
        ...
        rcm_edu.errors.JointLimitError: theta2 = -1.5708 rad is outside [-1.5708, -0.1745] rad by 1.2e-06 rad
        """
        tol = real(tol, "tol", "RCMParams.check_q", low=0.0)
        q = as_vectors(q, name)
        limits = self.limits
        below = limits[:, 0] - q
        above = q - limits[:, 1]
        excess = np.maximum(below, above)
        bad = excess > tol
        if bad.any():
            pose, where = first_bad(bad.any(axis=-1))
            joint = int(np.argmax(bad[pose]))
            count = int(bad.any(axis=-1).sum())
            more = "" if count == 1 else f" ({count} poses are outside the limits)"
            low, high = limits[joint]
            unit = JOINT_UNITS[joint]
            raise JointLimitError(  # the excess with significant digits: a micro-radian is not "0.0000"
                f"{JOINT_NAMES[joint]} = {q[pose][joint]:.4f} {unit}{where} is outside "
                f"[{low:.4f}, {high:.4f}] {unit} by {excess[pose][joint]:.4g} {unit}{more}"
            )
        return q


@dataclass(frozen=True)
class CameraSpec:
    """The eye-in-hand depth camera, as the renderer is asked for it.

    Attributes
    ----------
    width, height : int
        Image size in pixels; 1280x720 as in the seed. At most
        :data:`~rcm_edu.validation.MAX_IMAGE_SIDE` a side and :data:`~rcm_edu.validation.MAX_IMAGE_PIXELS`
        in all (:class:`~rcm_edu.errors.InputError` otherwise).
    fov_x_deg : float
        Horizontal field of view in degrees; 60 as the seed's simulator default.
        PyBullet asks for the vertical one: :attr:`fov_y_deg`.
    near, far : float
        Clipping planes, m. A pixel whose depth reaches ``far`` sees no surface.

    >>> round(CameraSpec().fov_y_deg, 3)
    35.983
    """

    width: int = 1280
    height: int = 720
    fov_x_deg: float = 60.0
    near: float = 0.01
    far: float = 2.0

    def __post_init__(self):
        check_image_size(self.width, self.height, "CameraSpec")
        real(self.fov_x_deg, "fov_x_deg", "CameraSpec", low=0.0, high=180.0, low_open=True, high_open=True,
             unit="deg")
        check_clip_planes(self.near, self.far, "CameraSpec")

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view in degrees, for the same focal length in pixels."""
        half_x = math.radians(self.fov_x_deg) / 2
        return math.degrees(2 * math.atan(math.tan(half_x) * self.height / self.width))


# --- the motors behind joints A, B and C (rcm_edu.control.actuators derives the joint limits) -----------------


@dataclass(frozen=True)
class Motor:
    """A brushed DC (gear)motor, optionally driving a lead screw, as one joint's actuator.

    The linear torque-speed line of a DC motor, ``omega = omega_0 (1 - T / T_stall)``, gives the
    speed still available at the torque limit; that is the joint's velocity limit here.

    Attributes
    ----------
    name : str
        What it is, as a catalogue would name it.
    stall_torque : float
        Stall torque at the output shaft (after any gearbox), N m.
    no_load_speed : float
        No-load speed at the output shaft, rad/s.
    torque_limit : float
        The torque we allow at the output shaft, N m (a gearbox or thermal rating).
    lead : float or None
        Lead of the screw, m per revolution, for a linear actuator; ``None`` for a rotary joint.
    screw_efficiency : float
        Efficiency of the screw (torque to force), 0..1.
    source : str
        Where the numbers come from.

    >>> round(MOTOR_C.effort_limit, 2), round(MOTOR_C.velocity_limit, 3)   # N, m/s
    (9.63, 0.667)
    """

    name: str
    stall_torque: float
    no_load_speed: float
    torque_limit: float
    lead: float | None = None
    screw_efficiency: float = 1.0
    source: str = ""

    @property
    def _per_radian(self) -> float:
        """Joint travel per radian of the output shaft: 1 (rad/rad) or lead / 2 pi (m/rad)."""
        return 1.0 if self.lead is None else self.lead / (2 * math.pi)

    @property
    def effort_limit(self) -> float:
        """Largest joint effort: N m for a rotary joint, N (``2 pi eta T / lead``) for the screw."""
        return self.torque_limit * (1.0 if self.lead is None else self.screw_efficiency) / self._per_radian

    @property
    def velocity_limit(self) -> float:
        """Joint speed available at the torque limit, rad/s or m/s, from the torque-speed line."""
        return self.no_load_speed * (1.0 - self.torque_limit / self.stall_torque) * self._per_radian


_RPM = 2 * math.pi / 60
_KG_CM = 9.80665e-2  # N m per kg cm
_POLOLU_37D = (
    "Pololu 37D metal gearmotors, 12 V (datasheet performance summary and product page "
    "pololu.com/product/1442: no-load speed, extrapolated stall torque; continuous loads "
    "recommended under 10 kg cm)"
)

#: Motor A (yaw): a 50:1 37 mm brushed gearmotor, 200 rpm, 21 kg cm stall, 10 kg cm allowed.
MOTOR_A = Motor("37D 12 V brushed DC gearmotor, 50:1", 21 * _KG_CM, 200 * _RPM, 10 * _KG_CM, source=_POLOLU_37D)
#: Motor B (pitch through the parallelogram): the same gearmotor as A.
MOTOR_B = Motor("37D 12 V brushed DC gearmotor, 50:1", 21 * _KG_CM, 200 * _RPM, 10 * _KG_CM, source=_POLOLU_37D)
#: Motor C (insertion): the same motor without gearbox (10,000 rpm, 0.5 kg cm stall) on an
#: 8 mm-lead screw (the 4-start T8 screw of 3-D printers), half the stall torque allowed,
#: screw efficiency 0.5 (acme-type screws: 0.2 to 0.7).
MOTOR_C = Motor("37D 12 V brushed DC motor (no gearbox) on an 8 mm-lead screw", 0.5 * _KG_CM, 10_000 * _RPM,
                0.25 * _KG_CM, lead=0.008, screw_efficiency=0.5, source=_POLOLU_37D)
#: The three joint actuators, in joint order (theta1, theta2, d).
MOTORS = (MOTOR_A, MOTOR_B, MOTOR_C)
