"""The TinyRenderer frustum: the OpenGL matrices that make PyBullet render a :class:`~rcm_edu.camera.PinholeCamera`.

The renderer's side of the camera, apart from the pinhole maths of :mod:`rcm_edu.camera` (which
any camera model, a real one included, shares). PyBullet takes a view and a projection matrix
as 16 floats each in column-major order (``np.reshape(P, (4, 4), order="F")`` is the matrix).
The OpenGL camera frame has x right, y up and looks down -z; the optical frame has x right,
y down, z forward. Measured for TinyRenderer (``notebooks/03x_renderer.ipynb``): a projection ``P``
renders the principal point ``cx = (W/2)(1 - P[0,2])``, ``cy = (H/2)(1 + P[1,2]) - 1`` in OpenCV
pixel indices. Pure numpy; :mod:`rcm_edu.sim` hands these matrices to ``pybullet.getCameraImage``.
"""

from __future__ import annotations

import numpy as np

from .camera import PinholeCamera
from .errors import InputError
from .validation import as_poses, check_finite, check_image_size, instance

#: ``OpenGL_optical R``: the rotation between the optical frame (x right, y down, z forward)
#: and the OpenGL camera frame (x right, y up, looking down -z). It is its own inverse.
OPTICAL_TO_OPENGL = np.diag([1.0, -1.0, -1.0])


def projection_matrix(camera: PinholeCamera) -> tuple[float, ...]:
    """The OpenGL projection (16 floats, column-major) that makes TinyRenderer render ``camera``.

    The inverse of :func:`pinhole_from_projection`: ``P[0,0] = 2 fx / W``, ``P[1,1] = 2 fy / H``,
    ``P[0,2] = 1 - 2 cx / W``, ``P[1,2] = 2 (cy + 1) / H - 1``, the clipping planes in the third
    row. For the centred camera that is the frustum shifted by half a pixel, ``P[0,2] = 1/W``,
    ``P[1,2] = 1/H``: the samples fall on pixel centres.

    >>> P = np.reshape(projection_matrix(PinholeCamera.from_spec()), (4, 4), order="F")
    >>> bool(np.isclose(P[0, 2], 1 / 1280) and np.isclose(P[1, 2], 1 / 720))
    True
    """
    cam = instance(camera, PinholeCamera, "camera", "projection_matrix")
    n, f = cam.near, cam.far
    P = np.zeros((4, 4))
    P[0, 0] = 2 * cam.fx / cam.width
    P[1, 1] = 2 * cam.fy / cam.height
    P[0, 2] = 1 - 2 * cam.cx / cam.width
    P[1, 2] = 2 * (cam.cy + 1) / cam.height - 1
    P[2, 2] = -(f + n) / (f - n)
    P[2, 3] = -2 * f * n / (f - n)
    P[3, 2] = -1.0
    return tuple(float(x) for x in P.flatten(order="F"))


def pinhole_from_projection(projection, width: int, height: int) -> PinholeCamera:
    """The camera that PyBullet's TinyRenderer renders with an OpenGL ``projection`` matrix, ``width x height`` px.

    ``projection`` is the 16 floats PyBullet hands over (column-major). Measured for
    TinyRenderer (``notebooks/03x_renderer.ipynb``): ``fx = P[0,0] W/2``, ``fy = P[1,1] H/2``,
    ``cx = (W/2)(1 - P[0,2])``, ``cy = (H/2)(1 + P[1,2]) - 1``; near and far from
    ``P[2,2] = -(f+n)/(f-n)``, ``P[2,3] = -2fn/(f-n)``. A symmetric frustum therefore gives
    ``(W/2, H/2 - 1)``, half a pixel off the image centre in each axis. A (4, 4) array must be
    the matrix itself (``np.reshape(P, (4, 4), order="F")``); its last row must be
    ``(0, 0, -1, 0)``, which a row-major reshape of the 16 floats is not.

    >>> P = [1.0, 0, 0, 0, 0, 16 / 9, 0, 0, 0, 0, -1.0100503, -1, 0, 0, -0.0201005, 0]
    >>> cam = pinhole_from_projection(P, 1280, 720)
    >>> cam.cx, cam.cy, round(cam.near, 6), round(cam.far, 3)
    (640.0, 359.0, 0.01, 2.0)
    """
    width, height = check_image_size(width, height, "pinhole_from_projection")
    P = check_finite(projection, "projection")
    if P.size != 16:
        raise InputError(f"projection must hold 16 floats (a 4x4 matrix), got {P.size}")
    P = P.reshape(4, 4, order="F") if P.ndim == 1 else P
    if P.shape != (4, 4) or not np.allclose(P[3], [0.0, 0.0, -1.0, 0.0], rtol=0.0, atol=1e-9):
        raise InputError(
            f"projection must be an OpenGL perspective matrix, whose last row is (0, 0, -1, 0); got "
            f"{np.reshape(P, (4, 4))[3].tolist()} (transposed? PyBullet's 16 floats are column-major: "
            "np.reshape(P, (4, 4), order='F'))"
        )
    near, far = P[2, 3] / (P[2, 2] - 1), P[2, 3] / (P[2, 2] + 1)
    return PinholeCamera(
        width, height, float(P[0, 0] * width / 2), float(P[1, 1] * height / 2),
        float((width / 2) * (1 - P[0, 2])), float((height / 2) * (1 + P[1, 2]) - 1), float(near), float(far),
    )


def opengl_pose(T_world_cam) -> np.ndarray:
    """``W_gl T``: the OpenGL camera frame (x right, y up, looking down -z) of an optical frame ``W_cam T``.

    Same origin; y and z flipped. Its own inverse: ``opengl_pose(opengl_pose(T)) == T``.

    >>> opengl_pose(np.eye(4))[:3, :3]
    array([[ 1.,  0.,  0.],
           [ 0., -1.,  0.],
           [ 0.,  0., -1.]])
    """
    T = as_poses(T_world_cam, "T_world_cam").copy()
    T[..., :3, :3] = T[..., :3, :3] @ OPTICAL_TO_OPENGL
    return T


def view_matrix(T_world_cam) -> tuple[float, ...]:
    """The OpenGL view matrix (16 floats, column-major, as PyBullet takes it) of an optical frame ``W_cam T``.

    ``gl_W T``, the inverse of :func:`opengl_pose`: it maps world points into the OpenGL camera frame.

    >>> V = np.reshape(view_matrix(np.eye(4)), (4, 4), order="F")
    >>> bool(np.allclose(V, np.diag([1.0, -1.0, -1.0, 1.0])))
    True
    """
    T = opengl_pose(T_world_cam)
    if T.shape != (4, 4):
        raise InputError(f"view_matrix: T_world_cam must be one pose of shape (4, 4), got shape {T.shape}")
    R, t = T[:3, :3], T[:3, 3]
    V = np.eye(4)
    V[:3, :3] = R.T
    V[:3, 3] = -R.T @ t
    return tuple(float(x) for x in V.flatten(order="F"))
