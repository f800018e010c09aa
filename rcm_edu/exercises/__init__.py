"""Checkers for the notebooks' exercises: run a student's function against the package's answer.

Each ``check_*`` function takes the student's function, runs it on many cases (seeded, so the
report is the same every time) and returns a :class:`CheckResult` whose message lists the cases
that fail and by how much, naming the mistake when it recognises one (the other IK branch, a finite
difference, Gazebo's principal point, the first entry into the band, ...). A function that raises
(``NotImplementedError`` in the student version of a notebook) is reported, not re-raised, so the
rest of the notebook still runs.

The checkers of each notebook live in its module (``nb01_fk`` for ``notebooks/01_fk.ipynb``, ...), each with its
``ANSWERS``; :mod:`.core` holds :class:`CheckResult`, the loop that runs the cases and :func:`same_as_package` (a
notebook's derivation against the package's result); :mod:`.answers` merges the answers and holds :func:`adopt` and
:func:`package_functions_used`.

:func:`adopt` lets the cells after an exercise use the student's function once it passes (the
package's answer, :data:`ANSWERS`, until then); :func:`package_functions_used` tells a graded test
whether an answer is the student's own or hands the work to rcm_edu (``grading/``, ``docs/instructor.md``).
"""


from .answers import ANSWERS, CHECKERS, adopt, package_functions_used
from .core import CheckResult, same_as_package
from .nb01_fk import check_axis_distance, check_fk, check_is_rotation
from .nb02_ik import check_ik, check_ik_branches, check_jacobian
from .nb03_camera import check_intrinsics, check_linearize_depth, check_pixel_to_camera
from .nb04_click import check_click_to_world, check_css_to_pixel, check_plan_click
from .nb04b_teleop import check_camera_velocity, check_damped_rate, check_dead_zone, check_jog_rate
from .nb05_control import check_payload_controller, check_pd_gains, check_settling_time
from .nb06_learn import check_decode_joints, check_encode_joints, check_task_error, check_workspace_sampler

__all__ = [
    "ANSWERS",
    "CHECKERS",
    "CheckResult",
    "adopt",
    "check_axis_distance",
    "check_camera_velocity",
    "check_click_to_world",
    "check_css_to_pixel",
    "check_damped_rate",
    "check_dead_zone",
    "check_decode_joints",
    "check_encode_joints",
    "check_fk",
    "check_ik",
    "check_ik_branches",
    "check_intrinsics",
    "check_is_rotation",
    "check_jacobian",
    "check_jog_rate",
    "check_linearize_depth",
    "check_payload_controller",
    "check_pd_gains",
    "check_pixel_to_camera",
    "check_plan_click",
    "check_settling_time",
    "check_task_error",
    "check_workspace_sampler",
    "package_functions_used",
    "same_as_package",
]
