"""The field in the 3D view: floor grid, head path, goal and obstacles (map frame, z up).

:func:`draw_field` adds a validated field's nodes through ``add`` (the scene's handle
registry, :class:`console.web.scene.SnakeScene`) and points the initial camera at it;
:func:`draw_obstacle` draws one obstacle of :mod:`controller.world.geometry` at t = 0, in a
frame that the scene translates for a moving obstacle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from controller.world.field import Field
from controller.world.geometry import Obstacle

Add = Callable[[str, Any], Any]
"""Registers a viser handle under its scene name and returns it."""


def yaw_wxyz(theta: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``theta`` about map z."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def draw_field(server: Any, fld: Field, add: Add) -> list[tuple[Any, Obstacle]]:
    """Draw ``fld`` on ``server`` (a ``viser.ViserServer``); returns the (frame handle,
    obstacle) pairs of the obstacles that move."""
    moving: list[tuple[Any, Obstacle]] = []
    sc = server.scene
    x0, y0, x1, y1 = (float(b) for b in fld.bounds)
    add("/map/grid", sc.add_grid(
        "/map/grid", width=x1 - x0, height=y1 - y0, cell_size=0.1, section_size=1.0,
        position=((x0 + x1) / 2, (y0 + y1) / 2, -0.002)))
    cx, cy, size = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0)
    cam = server.initial_camera
    cam.look_at = (cx, cy, 0.0)
    cam.position = (cx, cy - 0.55 * size, 0.65 * size)
    pts = np.concatenate([fld.path, np.full((len(fld.path), 1), 0.003)], axis=1)
    add("/field/path", sc.add_line_segments(
        "/field/path", points=np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32),
        colors=(40, 170, 40), thickness=0.008))
    gx, gy = fld.goal_center
    add("/field/goal", sc.add_cylinder(
        "/field/goal", radius=fld.goal_radius, height=0.002, color=(60, 200, 60),
        opacity=0.35, position=(float(gx), float(gy), 0.001), cast_shadow=False,
        receive_shadow=False))
    for k, ob in enumerate(fld.world.obstacles):
        # A frame per obstacle that a motion translates; the shape sits in it at t = 0.
        frame = add(f"/field/obstacles/{k}", sc.add_frame(
            f"/field/obstacles/{k}", show_axes=False))
        draw_obstacle(sc, add, f"/field/obstacles/{k}/shape", ob)
        if ob.motion is not None:
            moving.append((frame, ob))
    return moving


def draw_obstacle(sc: Any, add: Add, name: str, ob: Obstacle) -> None:
    """Draw one obstacle of :mod:`controller.world.geometry` (map frame, at t = 0)."""
    h = ob.height
    if ob.outline is None:  # circle
        add(name, sc.add_cylinder(
            name, radius=ob.radius, height=h, color=(170, 150, 110),
            position=(float(ob.center[0]), float(ob.center[1]), h / 2), opacity=0.8))
        return
    if ob.kind in ("box", "segment"):  # a rectangle: a solid box
        e0, e1 = ob.outline[1] - ob.outline[0], ob.outline[2] - ob.outline[1]
        length, width = float(np.hypot(*e0)), float(np.hypot(*e1))
        center = ob.outline.mean(axis=0)
        color = (160, 120, 90) if ob.kind == "box" else (150, 150, 150)
        add(name, sc.add_box(
            name, color=color, dimensions=(max(length, 1e-3), max(width, 3e-3), h),
            position=(float(center[0]), float(center[1]), h / 2),
            wxyz=yaw_wxyz(math.atan2(e0[1], e0[0])), opacity=0.8))
        return
    ring = np.concatenate([ob.outline, ob.outline[:1]])
    lo = np.concatenate([ring, np.zeros((len(ring), 1))], axis=1)
    hi = lo + [0.0, 0.0, h]
    segs = np.concatenate([np.stack([lo[:-1], lo[1:]], 1), np.stack([hi[:-1], hi[1:]], 1),
                           np.stack([lo[:-1], hi[:-1]], 1)]).astype(np.float32)
    add(name, sc.add_line_segments(name, points=segs, colors=(150, 150, 150),
                                         thickness=0.006))
