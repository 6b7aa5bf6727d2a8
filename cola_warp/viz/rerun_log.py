"""Rerun logging of the carry scene: static terrain once, then per-frame geoms, arrows and scalars per world."""

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from cola_warp.tasks import ColaEnv
from cola_warp.tasks.env import METRIC_NAMES
from cola_warp.viz import geometry as geo
from cola_warp.viz.geometry import BOX, CAPSULE, ELLIPSOID, SPHERE, GeomGroup

TIMELINE = "sim_time"
"""The timeline every frame is logged on (seconds of simulated time)."""
WORLD_SPACING = 4.5
"""Worlds are drawn side by side along y, this far apart (m); they all simulate at the origin."""
FORCE_SCALE = 0.01
"""Arrow length per newton of the support-body force (m/N)."""
GOAL_RGBA, VEL_RGBA, APPLIED_RGBA, FORCE_RGBA = (40, 200, 60), (220, 40, 40), (60, 120, 230), (240, 160, 20)
UNUSED_BOX = 1.5e-3
"""Object boxes whose half sizes are all below this are unused slots (shrunk to a point) and not drawn."""
SOLID = rr.components.FillMode.Solid


def world_path(w: int) -> str:
    """Entity path of world `w`."""
    return f"world_{w}"


class SceneLogger:
    """Logs one env's worlds to a rerun recording; `log_frame` takes the host arrays of `FrameGatherer.gather`."""

    def __init__(self, env: ColaEnv, world_ids: list[int], recording: rr.RecordingStream):
        self.env, self.world_ids, self.rec = env, list(world_ids), recording
        m = env.scene.model
        self.groups = geo.scene_groups(m, env.obj_body, env.support_body)
        self.has_object = bool(env.has_object)
        self.term_ids = [i for i, wgt in enumerate(env.t_weights.tolist()) if wgt != 0]
        support = [g for g in self.groups if g.name == "support"]
        self.support_geom = int(support[0].geom_ids[0]) if support and support[0].geom_ids.size else -1
        self.object_rgba = [np.asarray(env.scene.objects[w % len(env.scene.objects)].rgba) if self.has_object
                            else None for w in self.world_ids]  # fmt: skip

    # -- static -----------------------------------------------------------------------------------------
    def log_static(self) -> None:
        """Up axis, world offsets, terrain and the default layout (3D scene + time series)."""
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        grid = self.env.scene.grid
        terrain = [] if grid is not None else geo.terrain_geoms(self.env.scene.model)
        if grid is not None:  # one tiled terrain, shared: the worlds stand on their own tiles, not side by side
            vertices, triangles = geo.heightfield_mesh(grid)
            self.rec.log("terrain", rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles,
                         vertex_colors=geo.height_colors(vertices[:, 2])), static=True)  # fmt: skip
        spacing = 0.0 if grid is not None else WORLD_SPACING
        for w in self.world_ids:
            path = world_path(w)
            self.rec.log(path, rr.Transform3D(translation=[0.0, spacing * w, 0.0]), static=True)
            for g in terrain:
                self.rec.log(f"{path}/terrain/{g.name}", rr.Boxes3D(half_sizes=[g.half_size], centers=[g.center],
                             quaternions=[g.quat_xyzw], colors=[g.rgba], fill_mode=SOLID), static=True)  # fmt: skip
        self.rec.send_blueprint(self.blueprint())

    def blueprint(self) -> rrb.Blueprint:
        """The 3D scene on the left, metrics and reward terms of the logged worlds on the right."""

        def series(kind: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(name=kind, origin="/", contents=[f"+ /{world_path(w)}/{kind}/**"
                                      for w in self.world_ids])  # fmt: skip

        return rrb.Blueprint(rrb.Horizontal(rrb.Spatial3DView(name="scene", origin="/"),
                             rrb.Vertical(series("metrics"), series("rewards")), column_shares=[3, 2]),
                             collapse_panels=False)  # fmt: skip

    # -- per frame ---------------------------------------------------------------------------------------
    def log_frame(self, frame: dict[str, np.ndarray], t: float) -> None:
        """Logs one frame of every logged world at simulated time `t` (s)."""
        self.rec.set_time(TIMELINE, duration=t)
        quats = geo.mat_to_quat_xyzw(frame["geom_xmat"])
        for k, w in enumerate(self.world_ids):
            f = {name: a[k] for name, a in frame.items()}
            for group in self.groups:
                self._log_group(w, k, group, f, quats[k])
            self._log_arrows(w, f)
            self._log_scalars(w, f)

    def _log_group(self, w: int, k: int, group: GeomGroup, f: dict[str, np.ndarray], quats: np.ndarray) -> None:
        base = f"{world_path(w)}/{group.name}"
        for gtype, ids in group.by_type.items():
            pos, size, rgba = f["geom_xpos"][ids], f["geom_size"][ids], group.rgba[ids]
            if group.name == "object" and self.object_rgba[k] is not None:
                rgba = np.broadcast_to(self.object_rgba[k], rgba.shape)
            q = quats[ids]
            if gtype == CAPSULE:
                axis = f["geom_xmat"][ids][:, :, 2]  # capsule axis: local z; rerun capsules start at their origin
                self.rec.log(f"{base}/capsules", rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0],
                             translations=pos - axis * size[:, 1:2], quaternions=q, colors=rgba))  # fmt: skip
            elif gtype in (SPHERE, ELLIPSOID):
                half = np.repeat(size[:, :1], 3, axis=1) if gtype == SPHERE else size
                name = "spheres" if gtype == SPHERE else "ellipsoids"
                self.rec.log(f"{base}/{name}", rr.Ellipsoids3D(half_sizes=half, centers=pos, quaternions=q,
                             colors=rgba, fill_mode=SOLID))  # fmt: skip
            elif gtype == BOX:
                used = np.any(size > UNUSED_BOX, axis=1)
                self.rec.log(f"{base}/boxes", rr.Boxes3D(half_sizes=size[used], centers=pos[used],
                             quaternions=q[used], colors=rgba[used], fill_mode=SOLID))  # fmt: skip

    def _log_arrows(self, w: int, f: dict[str, np.ndarray]) -> None:
        """Goal velocity (green), current velocity (red), applied human velocity (blue), support force (orange)."""
        base = f"{world_path(w)}/arrows"
        if self.has_object:
            robot_end, human_end = f["robot_end"], f["human_end"]
            origin = (robot_end + human_end) / 2
            vel = f["obj_vel"]
            goal = np.r_[f["goal"][0:2], 0.0]  # the carry goal is in the world frame
        else:
            origin = f["root_pos"]
            vel = f["base_vel"]
            goal = np.r_[geo.yaw_rotate(f["goal"][0:2], geo.quat_yaw(f["root_quat"])), 0.0]
        self.rec.log(f"{base}/goal_velocity", rr.Arrows3D(vectors=[goal], origins=[origin], colors=[GOAL_RGBA],
                     radii=0.015))  # fmt: skip
        self.rec.log(f"{base}/object_velocity" if self.has_object else f"{base}/base_velocity",
                     rr.Arrows3D(vectors=[vel], origins=[origin], colors=[VEL_RGBA], radii=0.015))  # fmt: skip
        if self.has_object and self.support_geom >= 0:
            applied = np.r_[f["applied"][0:2], 0.0]
            self.rec.log(f"{base}/applied_velocity", rr.Arrows3D(vectors=[applied], origins=[human_end],
                         colors=[APPLIED_RGBA], radii=0.012))  # fmt: skip
            self.rec.log(f"{base}/support_force", rr.Arrows3D(vectors=[f["support_wrench"][0:3] * FORCE_SCALE],
                         origins=[f["geom_xpos"][self.support_geom]], colors=[FORCE_RGBA], radii=0.012))  # fmt: skip

    def _log_scalars(self, w: int, f: dict[str, np.ndarray]) -> None:
        """Every enabled reward term and the paper's four metrics (carry scenes only)."""
        base = world_path(w)
        names = self.env.reward_names
        for i in self.term_ids:
            self.rec.log(f"{base}/rewards/{names[i]}", rr.Scalars(float(f["terms"][i])))
        if not self.has_object:
            return
        for name, value in zip(METRIC_NAMES, frame_metrics(f), strict=True):
            self.rec.log(f"{base}/metrics/{name}", rr.Scalars(value))


def frame_metrics(f: dict[str, np.ndarray]) -> tuple[float, float, float, float]:
    """Lin./ang. velocity error, height error and interaction force of one world's frame."""
    lin = float(np.linalg.norm(f["base_vel"][0:2] - f["support_vel"][0:2]))
    ang = float(abs(f["base_yaw_rate"][0] - f["support_yaw_rate"][0]))
    height = float(abs(f["human_end"][2] - f["robot_end"][2]))
    force = float(np.linalg.norm(f["force"][0:2]))
    return lin, ang, height, force
