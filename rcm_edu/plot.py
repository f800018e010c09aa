"""Static matplotlib drawings of the RRP needle robot, for notebooks and the README.

The live 3-D view is :mod:`rcm_edu.viz` (meshcat); these drawings are what a notebook
keeps as a picture in its stored outputs. World frame, metres.
"""

from __future__ import annotations

import numpy as np

from .kinematics import camera_pose, fk
from .params import RCMParams
from .validation import default


def draw_robot(ax, q, params: RCMParams | None = None, target=None, frames: bool = True):
    """Draw the RRP chain at ``q`` on a 3-D matplotlib axis ``ax`` (world frame, m).

    The yaw axis (dotted), the remote centre (red dot), the needle from the remote centre
    to the tip (grey; it carries on behind the remote centre to the insertion carriage),
    the camera (a small blue square), the table top (z = 0) and, when ``frames``, the tip
    frame's axes (x red, y green, z blue). ``target`` (3,) is drawn as a black cross.
    """
    params = default(params, RCMParams, "params", "draw_robot")
    T = fk(q, params)
    centre, tip = params.remote_centre, T[:3, 3]
    axis = T[:3, 2]
    back = centre - 0.08 * axis
    ax.plot([0, 0], [0, 0], [0, params.l1 + 0.08], ":", color="0.4", lw=1)
    ax.plot(*np.column_stack([back, tip]), color="0.35", lw=3)
    ax.scatter(*centre, color="red", s=40, depthshade=False)
    cam = camera_pose(q, params)[:3, 3]
    ax.scatter(*cam, color="tab:blue", marker="s", s=25, depthshade=False)
    if frames:
        for k, colour in enumerate(("red", "green", "blue")):
            ax.plot(*np.column_stack([tip, tip + 0.05 * T[:3, k]]), color=colour, lw=1.5)
    if target is not None:
        ax.scatter(*np.asarray(target, float), color="black", marker="x", s=40, depthshade=False)
    grid = np.linspace(-0.35, 0.35, 2)
    gx, gy = np.meshgrid(grid, grid)
    ax.plot_surface(gx, gy, np.zeros_like(gx), color="tan", alpha=0.25)
    ax.set(xlim=(-0.35, 0.35), ylim=(-0.35, 0.35), zlim=(0, 0.45), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_box_aspect((1, 1, 0.45 / 0.7))
    return ax
