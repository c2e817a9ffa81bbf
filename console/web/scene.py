"""The viser 3D scene of the console (docs/design.md §10), built once and updated through handles.

Frames: everything is in the ``map`` frame (z up, robot in the plane z = 0); viser's world
frame is the map frame. Scene tree::

    /map/grid                 floor grid over the field bounds
    /map/occupancy            SLAM occupancy grid as an image (re-sent when its version changes)
    /field/path, /field/goal  the field's head path and goal disc
    /field/obstacles/<k>      the field's obstacles (polygon outlines, segments, circles, boxes)
    /snake/link_<i>           the front half of link i, l × body_width × body_height, at its
                              true height and pitch (magenta when lifted), i = 1..n
    /snake/link_<i>/rear      its rear half (pitched on its own: docs/body.md)
    /snake/link_<i>/wheel_l|r wheels of links 2..n at their axles (a lifted wheel is off the
                              floor); link 1 has a ball caster
    /snake/cmd                commanded head velocity (arrow along −e_1, length v_t · 2 s)
    /obstacles/points         fused obstacle points, coloured by source (link sensors, map)
    /scan/points              the latest laser scan
    /trail/estimate, /trail/true   head trails (estimated; true pose in the simulator)
    /plan/path, /plan/goal    the autonomy's plan and its goal (docs/autonomy.md)
    /plan/check               the local check's chosen arc, coloured by its verdict

:class:`SnakeScene` owns the handles and turns one ``ControlLoop.snapshot()`` into handle
updates (:meth:`SnakeScene.update`); :mod:`console.web.scene_field` draws the field, and
:class:`console.web.scene_runner.SceneUpdater` calls the update from its own thread at a
fixed rate. Big arrays (map, points) are sent only when they change.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections import deque
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from console.schema.state import LoopState, MapImage, Snapshot
from console.web.body_view import CASTER_BALL, body_poses, heights_and_attitudes, relative, wxyz_of
from console.web.scene_field import draw_field
from controller.kinematics import link_angles, link_centers
from controller.navigation.local_check import arcs
from controller.robot import RobotParams
from controller.world.field import FieldError, field_from_dict
from controller.world.geometry import Obstacle

log = logging.getLogger(__name__)

LINK_COLOR = (70, 110, 160)
HEAD_COLOR = (230, 140, 30)
LIFTED_COLOR = (230, 0, 200)  # magenta, as in the paper's figures
WHEEL_COLOR = (30, 30, 30)
SOURCE_COLORS = {1: (255, 120, 0), 2: (0, 150, 255)}  # link sensors, map (paper Fig. 18)
OTHER_SOURCE_COLOR = (120, 120, 120)
RAY_HEIGHT = 0.03  # m, the link sensors' beam height (docs/design.md §4 default)
RAY_HIT = (255, 140, 0)
RAY_MISS = (170, 170, 170)
PLAN_COLOR = (150, 40, 200)  # the autonomy's plan and goal
PLAN_Z = 0.006
CHECK_COLORS = {"clear": (0, 170, 80), "steered": (230, 160, 0), "blocked": (220, 0, 0)}


_WHEEL_AXES = Rotation.from_euler("X", -math.pi / 2).as_matrix()  # cylinder z -> link y


def _array(x: Any) -> np.ndarray:
    """``x`` as a float array (lists, tuples or arrays; None is empty); never raises on shape."""
    if x is None:
        return np.zeros(0)
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return np.zeros(0)


class SnakeScene:
    """viser scene nodes for one robot; call :meth:`update` with loop snapshots.

    Parameters
    ----------
    server : a ``viser.ViserServer`` (its ``scene`` API is used)
    robot : robot geometry (n, l, body_width, body_height, tread, wheels, caster)
    trail_length : head positions kept per trail
    """

    def __init__(self, server: Any, robot: RobotParams, trail_length: int = 2000) -> None:
        self.server = server
        self.scene = server.scene
        self.robot = robot
        self._handles: dict[str, Any] = {}
        self._only: tuple[str, ...] | None = None
        self._map_version: int | None = None
        self._map_sent = -1e9
        self.map_period = 2.0
        """Shortest interval between two occupancy map images sent to the browser (s)."""
        self._map_shape: tuple[int, ...] | None = None
        self._obstacle_key: tuple[np.ndarray, np.ndarray] | None = None
        self._scan_key: int | None = None
        self._field_key: str | None = None
        self._field_id: int | None = None
        self._moving: list[tuple[Any, Obstacle]] = []
        self._trail = {"estimate": deque(maxlen=trail_length),
                       "true": deque(maxlen=trail_length)}
        self._trail_sent = 0.0
        self._lifted: frozenset[int] | None = None
        self._build_robot()

    # -- nodes -----------------------------------------------------------------------------
    def _add(self, name: str, handle: Any) -> Any:
        self._handles[name] = handle
        if not self._shown(name):
            handle.visible = False
        return handle

    def node_names(self) -> list[str]:
        """Names of the scene nodes this scene created, sorted."""
        return sorted(self._handles)

    def show_only(self, prefixes: tuple[str, ...] | None) -> None:
        """Show only the nodes whose name starts with one of ``prefixes`` (None: all again),
        e.g. to look at one layer of the view at a time; nodes made later follow it."""
        self._only = prefixes
        for name, handle in self._handles.items():
            handle.visible = self._shown(name)

    def _shown(self, name: str) -> bool:
        return self._only is None or any(name.startswith(p) for p in self._only)

    def _build_robot(self) -> None:
        r, sc = self.robot, self.scene
        sc.set_up_direction("+z")
        try:  # the panel is our page: keep viser's own controls out of the way
            self.server.gui.configure_theme(control_width="small", show_logo=False,
                                            show_share_button=False)
            self.server.gui.main_panel.minimize()
        except Exception:  # pragma: no cover - cosmetic, older viser
            log.debug("viser theme not configured", exc_info=True)
        self._add("/map/grid", sc.add_grid("/map/grid", width=4.0, height=4.0, cell_size=0.1,
                                           section_size=1.0, position=(0.0, 0.0, -0.002)))
        # Each link: its front half (the node /snake/link_<i>) with its rear half, wheels and
        # caster as children, so each half takes its own pitch (docs/body.md).
        self.links, self.rears, self.wheels = [], [], []
        half = (r.l * 0.96, r.body_width, r.body_height)
        for i in range(1, r.n + 1):
            name = f"/snake/link_{i}"
            color = HEAD_COLOR if i == 1 else LINK_COLOR
            box = self._add(name, sc.add_box(name, color=color, dimensions=half,
                                             cast_shadow=False, receive_shadow=False))
            self.links.append(box)
            self.rears.append(self._add(f"{name}/rear", sc.add_box(
                f"{name}/rear", color=color, dimensions=half, cast_shadow=False,
                receive_shadow=False)))
            if i == 1:
                self.caster = self._add(f"{name}/caster", sc.add_icosphere(
                    f"{name}/caster", radius=CASTER_BALL, color=WHEEL_COLOR))
                continue
            for side in ("l", "r"):
                wname = f"{name}/wheel_{side}"
                self.wheels.append(self._add(wname, sc.add_cylinder(
                    wname, radius=r.wheel_radius, height=r.wheel_width, color=WHEEL_COLOR,
                    cast_shadow=False, receive_shadow=False)))
        self.cmd_arrow = self._add("/snake/cmd", sc.add_arrows(
            "/snake/cmd", points=np.array([[[0, 0, 0], [0, 0, 1e-3]]], dtype=np.float32),
            colors=(0, 200, 60), shaft_radius=0.006, head_radius=0.014, head_length=0.03,
            visible=False))

    # -- update ----------------------------------------------------------------------------
    def update(self, snap: Snapshot | None) -> None:
        """Apply one loop snapshot to the scene (called from the updater thread)."""
        if snap is None:
            return
        state, scene = snap.state, snap.scene
        with self.server.atomic():
            self._update_robot(state)
            self._update_field(scene.field, float(state.t or 0.0))
            self._update_map(scene.map)
            self._update_obstacles(scene.obstacles, scene.obstacle_sources)
            self._update_scan(scene.scan_points)
            self._update_rays(scene.sensor_rays, scene.sensor_hits)
            self._update_trails(state)
            self._update_autonomy(state)

    def _update_robot(self, state: LoopState) -> None:
        q = _array(state.q)
        r = self.robot
        if q.shape != (r.n + 2,) or not np.all(np.isfinite(q)):
            return
        theta = link_angles(q)
        p = link_centers(q, r.l, theta)
        lifted = frozenset(int(i) for i in state.lifted)
        z, attitude = heights_and_attitudes(state.z, state.psi, r)  # true heights when known
        pose = body_poses(q, z, attitude, r)
        for i, box in enumerate(self.links):
            front, front_R = pose["front"][i], pose["front_R"][i]
            box.position, box.wxyz = tuple(float(v) for v in front), wxyz_of(front_R)
            self.rears[i].position, self.rears[i].wxyz = relative(
                front, front_R, pose["rear"][i], pose["rear_R"][i])
            if i == 0:
                self.caster.position = relative(front, front_R, pose["caster"])[0]
                continue
            wheel_R = Rotation.from_euler("Z", theta[i]).as_matrix() @ _WHEEL_AXES
            for side in range(2):  # cylinder axis along the link's left normal
                self.wheels[2 * (i - 1) + side].position, self.wheels[2 * (i - 1) + side].wxyz = \
                    relative(front, front_R, pose["wheels"][i - 1, side], wheel_R)
        if lifted != self._lifted:
            for i, box in enumerate(self.links, start=1):
                color = LIFTED_COLOR if i in lifted else (HEAD_COLOR if i == 1 else LINK_COLOR)
                box.color = self.rears[i - 1].color = color
            self._lifted = lifted
        cmd = _array(state.cmd)
        v_t = float(cmd[0]) if cmd.size >= 1 and np.isfinite(cmd[0]) else 0.0
        if v_t > 1e-6:
            e1 = np.array([math.cos(theta[0]), math.sin(theta[0])])
            start = np.array([p[0, 0], p[0, 1], z[0] + r.body_height])
            tip = start + np.append(-e1 * (2.0 * v_t + 0.02), 0.0)
            self.cmd_arrow.points = np.array([[start, tip]], dtype=np.float32)
            self.cmd_arrow.visible = self._shown("/snake/cmd")
        elif self.cmd_arrow.visible:
            self.cmd_arrow.visible = False

    def _update_field(self, field: dict[str, Any] | None, t: float) -> None:
        if field is not None and id(field) != self._field_id:
            self._field_id = id(field)
            key = json.dumps(field, sort_keys=True, default=str)
            if key != self._field_key:
                self._field_key = key
                self._build_field(field)
        for handle, ob in self._moving:  # every moving obstacle, whatever its shape
            dx, dy = ob.offset(t)
            handle.position = (float(dx), float(dy), 0.0)

    def _build_field(self, doc: dict[str, Any]) -> None:
        for name in [n for n in self._handles if n.startswith("/field/")]:
            self._handles.pop(name).remove()
        self._moving = []
        try:
            fld = field_from_dict(doc, source="scene")
        except FieldError as exc:  # the loop validated it; a replayed file may not be
            log.warning("scene: cannot draw the field: %s", exc)
            return
        self._handles.pop("/map/grid").remove()
        self._moving = draw_field(self.server, fld, self._add)

    def _update_map(self, grid: MapImage | None) -> None:
        if grid is None or grid.image is None or grid.version == self._map_version:
            return
        now = time.monotonic()
        if now - self._map_sent < self.map_period:  # a PNG of the map is big: not every scan
            return
        self._map_sent = now
        image = np.asarray(grid.image)
        if image.ndim != 2 or image.size == 0:
            return
        self._map_version = grid.version
        res = float(grid.resolution)
        ox, oy = (float(v) for v in grid.origin)
        h, w = image.shape
        # image[r, c] is the cell at x = ox + (c + ½) res, y = oy + (r + ½) res (ROS
        # OccupancyGrid order). viser's image plane (ThreeAssets.tsx ViserImage: a
        # planeGeometry turned by π about x, texture flipY) puts row 0 at local −y and
        # column 0 at −x, which is this order already: no flip. Occupied is dark.
        shade = 255 - image.astype(np.uint8)
        rgb = np.repeat(shade[:, :, None], 3, axis=2)
        position = (ox + w * res / 2, oy + h * res / 2, -0.001)
        handle = self._handles.get("/map/occupancy")
        if handle is None or self._map_shape != image.shape:
            if handle is not None:
                handle.remove()
            self._add("/map/occupancy", self.scene.add_image(
                "/map/occupancy", rgb, render_width=w * res, render_height=h * res,
                format="png", position=position, cast_shadow=False, receive_shadow=False))
            self._map_shape = image.shape
        else:
            handle.image = rgb
            handle.position = position

    def _update_obstacles(self, points: Any, sources: Any) -> None:
        pts = np.zeros((0, 2)) if points is None else np.asarray(points, dtype=float).reshape(-1, 2)
        src = (np.zeros(len(pts), np.uint8) if sources is None
               else np.asarray(sources, dtype=np.uint8).reshape(-1))
        if len(src) != len(pts):
            src = np.zeros(len(pts), np.uint8)
        prev = self._obstacle_key
        if prev is not None and np.array_equal(prev[0], pts) and np.array_equal(prev[1], src):
            return
        self._obstacle_key = (pts.copy(), src.copy())
        colors = np.empty((len(pts), 3), np.uint8)
        colors[:] = OTHER_SOURCE_COLOR
        for s, c in SOURCE_COLORS.items():
            colors[src == s] = c
        xyz = np.concatenate([pts, np.full((len(pts), 1), 0.02)], axis=1).astype(np.float32)
        if len(xyz) == 0:  # viser needs at least one point: park one out of sight
            xyz, colors = np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8)
        handle = self._handles.get("/obstacles/points")
        if handle is None:
            self._add("/obstacles/points", self.scene.add_point_cloud(
                "/obstacles/points", points=xyz, colors=colors, point_size=0.015,
                point_shape="circle", precision="float32"))
        else:
            handle.points = xyz
            handle.colors = colors
        self._handles["/obstacles/points"].visible = len(pts) > 0 and self._shown("/obstacles/points")

    def _update_scan(self, scan: Any) -> None:
        if scan is None:
            return
        pts = np.asarray(scan, dtype=float).reshape(-1, 2)
        key = hash(pts.tobytes())
        if key == self._scan_key or len(pts) == 0:
            return
        self._scan_key = key
        xyz = np.concatenate([pts, np.full((len(pts), 1), self.robot.laser.height)],
                             axis=1).astype(np.float32)
        handle = self._handles.get("/scan/points")
        if handle is None:
            self._add("/scan/points", self.scene.add_point_cloud(
                "/scan/points", points=xyz, colors=(220, 30, 30), point_size=0.006,
                precision="float32"))
        else:
            handle.points = xyz

    def _update_rays(self, rays: Any, hits: Any) -> None:
        """Link range sensor rays (S, 2, 2), origin to hit (orange) or to maximum range (grey)."""
        segs = _array(rays)
        if segs.ndim != 3 or segs.shape[1:] != (2, 2) or not np.all(np.isfinite(segs)):
            return
        z = np.full(segs.shape[:2] + (1,), RAY_HEIGHT)
        pts = np.concatenate([segs, z], axis=-1).astype(np.float32)
        hit = _array(hits).astype(bool).reshape(-1)
        colors = np.where(hit[:, None, None] if hit.size == len(pts) else False,
                          np.array(RAY_HIT, np.uint8), np.array(RAY_MISS, np.uint8))
        colors = np.broadcast_to(colors, pts.shape).astype(np.uint8)
        handle = self._handles.get("/sensors/rays")
        if handle is None:
            self._add("/sensors/rays", self.scene.add_line_segments(
                "/sensors/rays", points=pts, colors=colors, thickness=0.002))
        else:
            handle.points = pts
            handle.colors = colors

    def _update_trails(self, state: LoopState) -> None:
        for key, q in (("estimate", state.q), ("true", state.q_true)):
            q = _array(q)
            if q.size < 2 or not np.all(np.isfinite(q[:2])):
                continue
            tr = self._trail[key]
            xy = (float(q[0]), float(q[1]))
            if not tr or math.dist(tr[-1], xy) > 0.003:
                tr.append(xy)
        now = time.monotonic()
        if now - self._trail_sent < 0.5:
            return
        self._trail_sent = now
        for key, color in (("estimate", (30, 90, 220)), ("true", (20, 20, 20))):
            tr = self._trail[key]
            if len(tr) < 2:
                continue
            pts = np.asarray(tr, dtype=np.float32)
            pts = np.concatenate([pts, np.full((len(pts), 1), 0.004, np.float32)], axis=1)
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            name = f"/trail/{key}"
            handle = self._handles.get(name)
            if handle is None:
                self._add(name, self.scene.add_line_segments(name, points=segs, colors=color,
                                                             thickness=0.004))
            else:
                handle.points = segs
                handle.colors = np.broadcast_to(np.asarray(color, np.uint8),
                                                (len(segs), 2, 3)).copy()

    def _update_autonomy(self, state: LoopState) -> None:
        """The plan (a line), its goal (a disc) and the local check's chosen arc."""
        au = state.autonomy
        plan = _array(None if au is None else au.plan)
        key = None if au is None else (au.plan_version, au.task, au.state == "stopped",
                                       tuple(au.goal or ()))
        if key != getattr(self, "_plan_key", None):
            self._plan_key = key
            if plan.ndim == 2 and len(plan) >= 2 and au.state != "stopped":
                xyz = np.concatenate([plan, np.full((len(plan), 1), PLAN_Z)], axis=1)
                segs = np.stack([xyz[:-1], xyz[1:]], axis=1).astype(np.float32)
                self._line("/plan/path", segs, PLAN_COLOR, 0.01)
            elif "/plan/path" in self._handles:
                self._handles["/plan/path"].visible = False
            goal = _array(None if au is None else au.goal)
            if goal.shape == (2,) and np.all(np.isfinite(goal)) and au.state != "stopped":
                handle = self._handles.get("/plan/goal")
                if handle is None:
                    handle = self._add("/plan/goal", self.scene.add_cylinder(
                        "/plan/goal", radius=0.06, height=0.004, color=PLAN_COLOR,
                        position=(0.0, 0.0, PLAN_Z), cast_shadow=False, receive_shadow=False))
                handle.position = (float(goal[0]), float(goal[1]), PLAN_Z)
                handle.visible = True
            elif "/plan/goal" in self._handles:
                self._handles["/plan/goal"].visible = False
        chk = None if au is None else au.check
        q = _array(state.q)
        if chk is None or not au.running or q.size < 3 or not np.all(np.isfinite(q[:3])):
            if "/plan/check" in self._handles:
                self._handles["/plan/check"].visible = False
            return
        pts = arcs(q[:3], np.array([chk.chosen], float), np.linspace(0.0, 2.0, 9))[0, :, :2]
        xyz = np.concatenate([pts, np.full((len(pts), 1), PLAN_Z + 0.01)], axis=1)
        segs = np.stack([xyz[:-1], xyz[1:]], axis=1).astype(np.float32)
        self._line("/plan/check", segs, CHECK_COLORS.get(chk.verdict, PLAN_COLOR), 0.006)

    def _line(self, name: str, segs: np.ndarray, color, thickness: float) -> None:
        handle = self._handles.get(name)
        colors = np.broadcast_to(np.asarray(color, np.uint8), segs.shape).copy()
        if handle is None:
            self._add(name, self.scene.add_line_segments(name, points=segs, colors=colors,
                                                         thickness=thickness))
        else:
            handle.points = segs
            handle.colors = colors
            handle.visible = True

    def clear_trails(self) -> None:
        for tr in self._trail.values():
            tr.clear()
