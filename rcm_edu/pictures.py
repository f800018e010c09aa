"""Pictures of the camera's frames: the renderer at a chosen pose, false-colour views and the JPEG encoder.

One place for what the click app, the teleop preview and the command line show, so a frame is
rendered by :meth:`rcm_edu.RCMSim.render` and encoded by :func:`jpeg` in one way everywhere. Imports
no widgets.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

from ._pybullet import pybullet
from .frame import Frame
from .sim import RCMSim


def render_from(sim: RCMSim, q) -> Frame:
    """The frame ``sim``'s camera would render with the robot at ``q``; the robot's state is left as it was.

    The joints are put at ``q`` for the render and their positions and velocities restored
    exactly afterwards; no physics step runs, so the world is as before the call.

    >>> from rcm_edu import CameraSpec
    >>> with RCMSim(camera=CameraSpec(160, 90)) as sim:
    ...     sim.reset([0.5, -0.8, 0.25])
    ...     q = sim.q
    ...     frame = render_from(sim, sim.params.home)
    ...     bool(np.array_equal(sim.q, q)), bool(np.allclose(frame.q, sim.params.home))
    (True, True)
    """
    q = sim.params.check_q(q)
    client, robot, joints = sim.client, sim.robot_id, sim.joint_indices
    saved = [state[:2] for state in pybullet.getJointStates(robot, joints, physicsClientId=client)]
    try:
        sim.reset(q)
        return sim.render()
    finally:
        for j, (position, velocity) in zip(joints, saved, strict=True):
            pybullet.resetJointState(robot, j, position, velocity, physicsClientId=client)


def depth_image(frame: Frame) -> np.ndarray:
    """The metric depth as grey levels (H, W, 3) uint8: near white, far dark, no surface black."""
    depth, surface = frame.depth, frame.surface
    if not surface.any():
        return np.zeros((*depth.shape, 3), np.uint8)
    near, far = float(depth[surface].min()), float(depth[surface].max())
    level = 1.0 - (depth - near) / max(far - near, 1e-9)
    grey = np.where(surface, 40 + 215 * level, 0).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def segmentation_image(frame: Frame, sim: RCMSim) -> np.ndarray:
    """The body seen at each pixel in a flat colour (H, W, 3) uint8: targets and the table in their
    scene colours, the robot white, the background black."""
    colours = {sim.table_id: sim.scene.table.rgba, sim.robot_id: (1.0, 1.0, 1.0, 1.0)}
    colours.update({i: t.rgba for i, t in zip(sim.target_ids, sim.scene.targets, strict=True)})
    lut = np.zeros((max(colours) + 2, 3), np.uint8)
    for body, rgba in colours.items():
        lut[body + 1] = np.rint(255 * np.array(rgba[:3]))
    return lut[np.clip(frame.seg, -1, len(lut) - 2) + 1]


def mark_pixel(picture: np.ndarray, u: float, v: float, rgb=(255, 140, 0)) -> np.ndarray:
    """A copy of ``picture`` (H, W, 3) with a ring and a cross at pixel ``(u, v)``."""
    image = Image.fromarray(np.ascontiguousarray(picture))
    draw = ImageDraw.Draw(image)
    r = max(6, picture.shape[1] // 90)
    draw.ellipse([u - r, v - r, u + r, v + r], outline=rgb, width=2)
    draw.line([u - 2 * r, v, u - r / 2, v], fill=rgb, width=2)
    draw.line([u + r / 2, v, u + 2 * r, v], fill=rgb, width=2)
    draw.line([u, v - 2 * r, u, v - r / 2], fill=rgb, width=2)
    draw.line([u, v + r / 2, u, v + 2 * r], fill=rgb, width=2)
    return np.asarray(image)


def jpeg(picture: np.ndarray, quality: int = 88) -> bytes:
    """``picture`` (H, W, 3) uint8 as JPEG bytes: the one encoder of every live image (app, teleop, preview).

    >>> jpeg(np.zeros((4, 6, 3), np.uint8))[:2] == bytes([0xFF, 0xD8])  # a JPEG's start-of-image marker
    True
    """
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(picture)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()
