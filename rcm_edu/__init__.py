"""rcm_edu: a remote-centre-of-motion needle robot, from its kinematics to click-to-target.

The pure-math layer (parameters, symbolic model, kinematics, camera) imports only numpy
and sympy. The simulator, viewer and widgets are imported on first use, so
``import rcm_edu`` starts nothing.

>>> import rcm_edu
>>> rcm_edu.tip_position(rcm_edu.RCMParams().home).round(3)[[0, 2]]
array([-0.1  ,  0.127])
"""

from importlib import import_module

from .camera import PinholeCamera, linearize_depth, pixel_to_world
from .errors import InputError, JointLimitError, NoSurfaceError, UnreachableError
from .frame import Frame
from .kinematics import axis_distance_to_remote_centre, camera_pose, fk, ik, jacobian, tip_position
from .params import CameraSpec, RCMParams

__version__ = "0.1.0"

# Public names that live in modules with heavy dependencies (pybullet, meshcat, ipywidgets, sklearn),
# imported on first access.
_LAZY = {
    "ClickApp": ".app",
    "LearnedIK": ".learn",
    "RCMSim": ".sim",
    "RobotModel": ".sim",
    "Teleop": ".teleop",
    "Viewer": ".viz",
}

__all__ = [
    "CameraSpec",
    "Frame",
    "InputError",
    "JointLimitError",
    "NoSurfaceError",
    "PinholeCamera",
    "RCMParams",
    "UnreachableError",
    "axis_distance_to_remote_centre",
    "camera_pose",
    "fk",
    "ik",
    "jacobian",
    "linearize_depth",
    "pixel_to_world",
    "tip_position",
    *_LAZY,
]


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'rcm_edu' has no attribute {name!r}")
