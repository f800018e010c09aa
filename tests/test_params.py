"""Parameter checks: the robot's and the camera's numbers are refused when they cannot be right."""

import math

import numpy as np
import pytest

from rcm_edu import CameraSpec, InputError, JointLimitError, PinholeCamera, RCMParams, linearize_depth
from rcm_edu.camera import depth_to_buffer


@pytest.mark.parametrize("link_lengths", [(0.2, 0.0), (-0.1, 0.12), (math.nan, 0.12), (0.2, math.inf)])
def test_link_lengths_must_be_finite_and_positive(link_lengths):
    with pytest.raises(InputError, match=r"RCMParams\.link_lengths must be two finite lengths > 0 m"):
        RCMParams(link_lengths=link_lengths)


def test_link_lengths_must_be_two_numbers():
    with pytest.raises(InputError, match=r"RCMParams\.link_lengths must be two finite lengths > 0 m, got \(0\.2,\)"):
        RCMParams(link_lengths=(0.2,))


def test_home_must_lie_inside_the_joint_limits():
    with pytest.raises(JointLimitError, match=r"RCMParams\.home: theta2 = 0\.5000 rad is outside .* by 0\.6745 rad"):
        RCMParams(home=(0.0, 0.5, 0.2))
    with pytest.raises(JointLimitError, match=r"RCMParams\.home: d = 0\.2000 m is outside \[0\.0500, 0\.1500\] m"):
        RCMParams(d_limits=(0.05, 0.15))
    with pytest.raises(InputError, match=r"RCMParams\.home: home must be finite; home\[1\] is nan"):
        RCMParams(home=(0.0, math.nan, 0.2))
    with pytest.raises(InputError, match=r"home must have shape \(\.\.\., 3\)"):
        RCMParams(home=(0.0, -1.0))
    # A home inside limits that are not the defaults is accepted.
    assert RCMParams(d_limits=(0.05, 0.15), home=(0.0, -1.0, 0.1)).home == (0.0, -1.0, 0.1)


@pytest.mark.parametrize(("near", "far"), [(0.01, math.inf), (0.0, 2.0), (-0.01, 2.0), (2.0, 1.0), (math.nan, 2.0)])
def test_clipping_planes_are_checked_in_one_place(near, far):
    pattern = r"needs finite clipping planes 0 < near < far, got near=.* m, far=.* m"
    with pytest.raises(InputError, match=r"CameraSpec " + pattern):
        CameraSpec(near=near, far=far)
    with pytest.raises(InputError, match=r"PinholeCamera " + pattern):
        PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5, near=near, far=far)
    with pytest.raises(InputError, match=r"linearize_depth " + pattern):
        linearize_depth([0.0, 0.5, 1.0], near, far)
    with pytest.raises(InputError, match=r"depth_to_buffer " + pattern):
        depth_to_buffer([0.5], near, far)


def test_linearize_depth_with_an_infinite_far_plane_is_refused_not_nan():
    # Before the check, far = inf gave inf * near / (inf - inf * b) = nan.
    with pytest.raises(InputError):
        linearize_depth(np.array([0.5]), 0.01, math.inf)


@pytest.mark.parametrize(("width", "height"), [(0, 720), (1280, -1), (640.5, 480), (1280, 0.0)])
def test_image_size_is_checked_with_one_message(width, height):
    pattern = rf"size must be positive integers \(pixels\), got {width}x{height}"
    with pytest.raises(InputError, match=r"CameraSpec " + pattern):
        CameraSpec(width=width, height=height)
    with pytest.raises(InputError, match=r"PinholeCamera " + pattern):
        PinholeCamera(width, height, 500.0, 500.0, 319.5, 239.5)


def test_the_urdf_names_its_actuated_joints_as_params_does():
    import xml.etree.ElementTree as ET

    from rcm_edu.params import JOINT_NAMES
    from rcm_edu.robot import urdf

    joints = ET.fromstring(urdf(RCMParams())).findall("joint")
    assert tuple(j.get("name") for j in joints if j.get("type") != "fixed") == JOINT_NAMES


def test_the_urdf_weighs_each_link_with_the_mass_params_defines():
    import xml.etree.ElementTree as ET

    from rcm_edu.params import MASSES
    from rcm_edu.robot import LINK_NAMES, urdf

    links = ET.fromstring(urdf(RCMParams())).findall("link")
    assert {link.get("name"): float(link.find("inertial/mass").get("value")) for link in links} == dict(MASSES)
    assert set(MASSES) == set(LINK_NAMES)
    with pytest.raises(TypeError):
        MASSES["needle"] = 1.0  # one definition, read-only: a notebook cannot change the robot behind the URDF


def test_importing_rcm_edu_loads_no_heavy_dependency():
    import subprocess
    import sys

    heavy = ["pybullet", "sympy", "ipywidgets", "meshcat", "sklearn"]
    code = f"import sys, rcm_edu; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_a_limit_overshoot_is_printed_with_significant_digits_never_as_zero():
    micro = r"^theta2 = -1\.5708 rad is outside \[-1\.5708, -0\.1745\] rad by 1\.2e-06 rad$"
    with pytest.raises(JointLimitError, match=micro):
        RCMParams().check_q([0.0, -math.pi / 2 - 1.2e-6, 0.2])
    nano = r"^d = 0\.4500 m at index 1 is outside \[0\.0500, 0\.4500\] m by 3e-08 m$"
    with pytest.raises(JointLimitError, match=nano):
        RCMParams().check_q([[0.0, -1.0, 0.2], [0.0, -1.0, 0.45 + 3e-8]])


def test_a_batch_of_poses_names_its_first_bad_pose_as_ik_names_its_first_bad_target():
    q = np.array([RCMParams().home] * 5)
    q[[2, 4], 2] = 0.9
    one_axis = (r"^d = 0\.9000 m at index 2 is outside "
                r"\[0\.0500, 0\.4500\] m by 0\.45 m \(2 poses are outside the limits\)$")
    with pytest.raises(JointLimitError, match=one_axis):
        RCMParams().check_q(q)
    with pytest.raises(JointLimitError, match=r"^d = 0\.9000 m at index \(1, 0\) is outside"):
        RCMParams().check_q(q.reshape(5, 1, 3)[[0, 2]])
