"""MjSpec scene builder: G1 + carried object + support body (the simulated human) + terrain.

The robot starts in its "carry" keyframe (the public COLA release's pose: arms forward, palms facing each
other in front of the pelvis). The support body is a top-level free body standing in for the human's hands
at the object's far end. The object hangs from it by a 6-DoF joint (3 slides + 3 hinges) with friction,
damping and limits and no spring inside the limits, and is welded to both palms' grasp points at the reset
pose (the G1 has no fingers: the welds are the grasp; by default they pass forces only, see
`SceneConfig.grasp_torquescale`). The object collides with the floor and with the
robot's legs, torso and upper arms, not with the forearms and hands that hold it; the support body
collides with nothing. Of the robot, only the feet stand on a tiled heightfield (MJWarp collides a heightfield prism
by prism, and the other seventeen robot geoms cost as much there as the feet while only ever touching it in a
fall); a fall is found geometrically instead (`kernels.terminations.flag_grounded_bodies`), on every terrain.
"""

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from cola_warp.assets.objects import MAX_BOXES, ObjectSpec, resolve_objects
from cola_warp.assets.terrain import TILE_TYPES, TerrainGrid, add_heightfield, build_grid

G1_XML = Path(__file__).with_name("g1.xml")
PALM_BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link")
GRASP_SITES = ("left_grasp", "right_grasp")
"""Where the palms hold the object (the rubber hands' origin, the release's palm point)."""
KEYFRAME = "carry"
"""The G1 keyframe every world resets to."""
HOLDING_BODIES = ("left_elbow_link", "right_elbow_link")
"""Roots of the forearm-and-hand subtrees that hold the object and so do not collide with it."""
FOOT_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")
ANKLE_JOINTS = ("ankle_pitch", "ankle_roll")
"""Joint-name fragments of the ankles (their own action-rate and limit penalties)."""
VELOCITY_LIMITS = {"hip_roll": 20.0, "knee": 20.0, "hip_pitch": 32.0, "hip_yaw": 32.0, "waist_yaw": 32.0,
                   "wrist_pitch": 22.0, "wrist_yaw": 22.0}  # fmt: skip
"""Joint velocity limits by joint-name fragment, rad/s: the motors' (7520-22 20, 7520-14 32, 4010 22); every other
joint (the 5020s and the 4-bar pairs of 5020s) 37. MuJoCo has no velocity limit: a reward term reads these."""
DEFAULT_VELOCITY_LIMIT = 37.0
OBJECT_JOINTS = ("obj_x", "obj_y", "obj_z", "obj_roll", "obj_pitch", "obj_yaw")
TERRAINS = ("flat", "slope", "tiles", *TILE_TYPES[1:])
"""flat; slope (one ramp ahead, for the carry eval); tiles (every tile type, a column each, levels as rows); or the
tiles of one type."""

SOLE_CONTACTS = ("planes", "heightfield")
"""How sole spheres meet a tiled terrain: planes the world moves under them (`cola_warp.sole_planes`) or MJWarp's
heightfield collider."""
FOOT_COLLIDERS = ("spheres", "box", "capsules")
"""Foot collision geometry: four spheres at the corners of the reference's seven sole capsules, the box bounding
those capsules, or the capsules themselves."""

# Collision groups: robot (type 2, affinity 1) meets the floor and ramp (type 1) but not itself; the feet also meet
# the heightfield (type 8); the object (type 4, affinity 1 | 8) meets every ground and the robot geoms whose affinity
# also has bit 4 (all but forearms and hands); the support body meets nothing.
ROBOT_CONTYPE, FLOOR_CONTYPE, OBJECT_CONTYPE, TERRAIN_CONTYPE = 2, 1, 4, 8
SOLE_PLANE_CONTYPE = 16
"""Contype of the first sole sphere's plane; sphere k's is this << k, in its affinity and no other geom's."""


@dataclass(frozen=True)
class SceneConfig:
    """What goes into the scene and how the simulated human is attached."""

    object: str | None = "box"
    """Carried object name, "mixed" (all four, one per world in turn) or None for the robot alone."""
    terrain: str = "flat"
    """One of TERRAINS."""
    slope_deg: float = 8.0
    """Slope angle in degrees (terrain "slope": uphill along +x, from `slope_start`)."""
    slope_start: float = 0.5
    """Terrain "slope": x where the ramp starts, m: past the robot's toes at reset and short of every object's far
    end (the box's is 0.84 m ahead), so every carry starts with the human on the ramp and the robot below it."""
    terrain_levels: int = 10
    """Tiled terrains: rows of tiles, from flat (level 0) to the hardest."""
    tile_size: float = 8.0
    """Tiled terrains: edge of a square tile, m."""
    terrain_resolution: float = 0.1
    """Tiled terrains: heightfield spacing, m."""
    terrain_seed: int = 0
    """Tiled terrains: seed of the rough tiles."""
    foot_collider: str = "spheres"
    """One of FOOT_COLLIDERS. On a heightfield MJWarp tests each foot geom against every prism under it: a sphere
    (a point with a margin) is the cheapest test, a box (penetration by EPA) the dearest; "capsules" are fourteen
    pairs."""
    sole_contact: str = "planes"
    """One of SOLE_CONTACTS: how sphere feet meet a tiled terrain. "planes": each sole sphere meets a plane of its
    own that the world puts tangent to the terrain under it before every physics step (one analytic contact at the
    surface point nearest the centre); "heightfield": MJWarp's heightfield collider (a GJK test per prism under the
    sphere, up to four contacts). The scene's MJCF (`Scene.xml`) always has the heightfield."""
    timestep: float = 0.005
    """Physics timestep, s."""
    support_mass: float = 3.0
    """Mass of the support body (the human's hands), kg; its weight is compensated by the controller."""
    support_inertia: float = 0.05
    """Diagonal inertia of the support body, kg m^2."""
    slide_damping: float = 100.0
    """Damping of the three object slides, N s/m."""
    slide_range: float = 0.02
    """Travel limit of each object slide, ± m (the play of the human's grip)."""
    hinge_damping: float = 2.0
    """Damping of the three object hinges, N m s/rad."""
    hinge_range: tuple[float, float, float] = (0.3, 0.5, 0.3)
    """Travel limits of the roll, pitch and yaw hinges, ± rad."""
    joint_friction: float = 0.5
    """Friction loss on each of the six object joints, N or N m."""
    grasp_torquescale: float = 0.0
    """Weight of the palm welds' angular part (MuJoCo's weld torquescale). 0: each palm holds a point of the object
    (the paper's box between the hands): the welds pass forces only, the pair fixes the object's roll and yaw in the
    hands and leaves it free to pivot about the line through both palms. 1: a rigid clamp, which loads each wrist
    with the object's pitch moment (11 Nm within 0.26 s for the box, over the G1's 5 Nm wrist pitch and yaw limit)."""
    object_meets_robot: bool = True
    """The object collides with the robot's legs, torso and upper arms (off: only with the floor, for comparison)."""
    solver_iterations: int = 20
    """Newton solver iterations."""

    def __post_init__(self) -> None:
        if self.terrain not in TERRAINS:
            raise ValueError(f"unknown terrain {self.terrain!r}; choose one of {list(TERRAINS)}")
        if self.foot_collider not in FOOT_COLLIDERS:
            raise ValueError(f"unknown foot_collider {self.foot_collider!r}; choose one of {list(FOOT_COLLIDERS)}")
        if self.sole_contact not in SOLE_CONTACTS:
            raise ValueError(f"unknown sole_contact {self.sole_contact!r}; choose one of {list(SOLE_CONTACTS)}")
        if self.object is not None:
            resolve_objects(self.object)
        if self.terrain_levels < 1 or self.tile_size <= 2 * 1.0 or self.terrain_resolution <= 0:
            raise ValueError("terrain_levels must be at least 1, tile_size above 2 m, terrain_resolution positive")
        if self.timestep <= 0:
            raise ValueError(f"timestep must be positive, got {self.timestep}")
        if not 0.0 <= self.grasp_torquescale <= 1.0:
            raise ValueError(f"grasp_torquescale must lie in [0, 1], got {self.grasp_torquescale}")
        if self.slope_start < 0:
            raise ValueError(f"slope_start must not be negative (the robot spawns on flat ground): {self.slope_start}")


@dataclass
class Scene:
    """A compiled scene and the facts the world and the task kernels need about it."""

    model: mujoco.MjModel
    """The compiled MuJoCo model (keyframe 0 is the reset state of world 0)."""
    xml: str
    """The scene as MJCF, for native MuJoCo (sim-to-sim replay)."""
    config: SceneConfig
    """What was built."""
    objects: list[ObjectSpec] = field(default_factory=list)
    """Objects carried, world w carries objects[w % len(objects)]; empty for the robot alone."""
    grip: float = 0.0
    """Half distance between the palms' grasp points at the carry pose, m."""
    robot_end: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """World position of the object's robot end (midway between the grasp points) at reset."""
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, MAX_BOXES, 7)))
    """(n_objects, MAX_BOXES, 7) box layouts: half-size xyz, centre xyz, stretch flag."""
    mass_props: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    """(n_objects, 7): mass, centre of mass xyz, diagonal inertia xyz, at default size."""
    grid: TerrainGrid | None = None
    """The tiled terrain's heights and layout (None on flat ground and the slope)."""
    sole_planes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    """(K, 2) geom ids: each sole sphere and the plane it meets the terrain through (empty unless tiled terrain,
    sphere feet and sole_contact "planes")."""

    def body(self, name: str) -> int:
        """Body id by name."""
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def site(self, name: str) -> int:
        """Site id by name."""
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)

    @property
    def has_object(self) -> bool:
        """Whether the scene carries an object (stages 2-3) or is the robot alone (stage 1)."""
        return bool(self.objects)


def _robot_spec(cfg: SceneConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(G1_XML))
    # the description's IMU sensors go: every observation is read from qpos and qvel, and MJWarp would evaluate them
    # on every physics step (the accelerometer alone adds a post-constraint pass over the bodies and contacts)
    for item in [*spec.keys, *spec.sensors]:
        spec.delete(item)
    spec.option.timestep = cfg.timestep
    spec.option.iterations = cfg.solver_iterations
    spec.option.ls_iterations = 10
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    return spec


def collider_spheres(model: mujoco.MjModel, body: int) -> tuple[np.ndarray, np.ndarray]:
    """A body's colliding geoms as spheres in its frame: (K, 3) centres and (K,) radii (a sphere itself, a
    capsule's two end spheres, a box's eight corners with radius 0)."""
    points, radii = [], []
    for g in np.flatnonzero((model.geom_bodyid == body) & (model.geom_contype != 0)):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        size, kind = model.geom_size[g], model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            local, r = np.zeros((1, 3)), size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            local, r = np.outer([-1.0, 1.0], [0.0, 0.0, size[1]]), size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            local, r = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * size, 0.0
        else:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g))
            raise ValueError(f"geom {name} is not a sphere, capsule or box")
        points += list(model.geom_pos[g] + local @ rot.reshape(3, 3).T)
        radii += [r] * len(local)
    return np.array(points).reshape(-1, 3), np.array(radii)


def _sole_box(model: mujoco.MjModel, foot: int) -> tuple[np.ndarray, np.ndarray]:
    """(centre, half-size) in the foot body's frame of the box bounding the foot's colliders (the capsules)."""
    points, radii = collider_spheres(model, foot)
    lo, hi = (points - radii[:, None]).min(0), (points + radii[:, None]).max(0)
    return (lo + hi) / 2, (hi - lo) / 2


def _set_feet(spec: mujoco.MjSpec, robot: mujoco.MjModel, collider: str) -> None:
    """Feet meet the heightfield too; "box" and "spheres" swap each foot's capsules for the box bounding them or
    for spheres of the capsules' radius at that box's bottom corners (the same sole outline, friction and lowest
    point). Sphere feet also get that box as a geom that collides with nothing, so that renders and Rerun show a
    sole rather than four dots."""
    for name in FOOT_BODIES:
        body = spec.body(name)
        capsules = [g for g in body.geoms if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE and g.contype]
        first = capsules[0]
        style = dict(contype=first.contype, conaffinity=first.conaffinity | TERRAIN_CONTYPE, condim=first.condim,
                     friction=first.friction, group=first.group, rgba=first.rgba)  # fmt: skip
        if collider == "capsules":
            for g in capsules:
                g.conaffinity = style["conaffinity"]
            continue
        centre, half = _sole_box(robot, mujoco.mj_name2id(robot, mujoco.mjtObj.mjOBJ_BODY, name))
        side = name.split("_")[0]
        if collider == "box":
            body.add_geom(name=f"{side}_sole_collision", type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=centre, **style)
        else:
            r = first.size[0]
            for i, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
                corner = centre + np.array([sx * (half[0] - r), sy * (half[1] - r), r - half[2]])
                body.add_geom(name=f"{side}_sole{i}_collision", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0],
                              pos=corner, **style)  # fmt: skip
            body.add_geom(name=f"{side}_sole_visual", type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=centre,
                          contype=0, conaffinity=0, density=0.0, group=first.group, rgba=first.rgba)  # fmt: skip
        for g in capsules:
            spec.delete(g)


def _add_sole_planes(spec: mujoco.MjSpec) -> None:
    """Takes the sole spheres off the heightfield and gives each a plane of its own (contact parameters of the
    heightfield, invisible) on a mocap body that `cola_warp.sole_planes` poses. The bodies come after every other,
    so every other body and geom keeps the id it has in the scene's MJCF."""
    terrain = spec.geom("terrain")
    spheres = [g for name in FOOT_BODIES for g in spec.body(name).geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE]
    for k, sphere in enumerate(spheres):
        bit = SOLE_PLANE_CONTYPE << k
        sphere.conaffinity = (sphere.conaffinity & ~TERRAIN_CONTYPE) | bit
        body = spec.worldbody.add_body(name=f"{sphere.name}_ground", mocap=True)
        body.add_geom(name=f"{sphere.name}_ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.05, 0.05, 0.01],
                      contype=bit, conaffinity=0, condim=terrain.condim, friction=terrain.friction,
                      solref=terrain.solref, solimp=terrain.solimp, solmix=terrain.solmix, priority=terrain.priority,
                      margin=terrain.margin, gap=terrain.gap, group=5, rgba=[0, 0, 0, 0])  # fmt: skip


def _sole_plane_pairs(model: mujoco.MjModel) -> np.ndarray:
    """(K, 2) geom ids of each sole sphere and its plane (see `_add_sole_planes`)."""
    pairs = []
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.endswith("_ground") and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            pairs.append((mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name[: -len("_ground")]), g))
    return np.array(pairs, dtype=int).reshape(-1, 2)


def _carry_qpos(model: mujoco.MjModel) -> np.ndarray:
    g1 = mujoco.MjModel.from_xml_path(str(G1_XML))
    q = model.qpos0.copy()
    q[: g1.nq] = g1.key(KEYFRAME).qpos
    return q


def terrain_grid(cfg: SceneConfig) -> TerrainGrid | None:
    """The tiled terrain a config asks for, or None."""
    if cfg.terrain in ("flat", "slope"):
        return None
    types = TILE_TYPES if cfg.terrain == "tiles" else (cfg.terrain,) * len(TILE_TYPES)
    return build_grid(types, cfg.terrain_levels, cfg.tile_size, cfg.terrain_resolution, cfg.terrain_seed)


def _add_terrain(spec: mujoco.MjSpec, cfg: SceneConfig, grid: TerrainGrid | None) -> None:
    world = spec.worldbody
    world.add_light(pos=[0, 0, 3], dir=[0, 0, -1])
    below = float(grid.heights.min()) - 0.05 if grid is not None else 0.0  # under the heightfield, if any
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], pos=[0, 0, below],
        contype=FLOOR_CONTYPE, conaffinity=0, rgba=[0.85, 0.85, 0.8, 1],
    )  # fmt: skip
    if grid is not None:
        add_heightfield(spec, grid, TERRAIN_CONTYPE)
    if cfg.terrain == "slope":
        angle = np.deg2rad(cfg.slope_deg)
        half_len, half_thick, start = 5.0, 0.1, cfg.slope_start
        # top face passes through (start, 0, 0), rising along +x
        centre = np.array([start + half_len * np.cos(angle), 0.0, half_len * np.sin(angle)])
        centre -= half_thick * np.array([-np.sin(angle), 0.0, np.cos(angle)])
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, np.array([0.0, -1.0, 0.0]), angle)
        world.add_geom(
            name="slope", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_len, 2.0, half_thick],
            pos=centre, quat=quat, contype=FLOOR_CONTYPE, conaffinity=0, rgba=[0.7, 0.75, 0.8, 1],
        )  # fmt: skip


def _add_support_and_object(spec: mujoco.MjSpec, cfg: SceneConfig, obj: ObjectSpec, end: np.ndarray, grip: float):
    support = spec.worldbody.add_body(name="support", pos=end + np.array([obj.length, 0.0, 0.0]))
    support.add_freejoint(name="support_free")
    support.mass = cfg.support_mass
    support.inertia = [cfg.support_inertia] * 3
    support.ipos, support.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # the controller's wrench acts at the origin
    support.explicitinertial = True
    support.add_geom(
        name="support_hands", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.06, 0, 0],
        contype=0, conaffinity=0, density=0, group=1, rgba=[0.9, 0.3, 0.3, 1],
    )  # fmt: skip
    body = support.add_body(name="object", pos=[-obj.length, 0.0, 0.0])
    com, inertia = obj.mass_properties(grip)
    body.mass, body.ipos, body.inertia, body.explicitinertial = obj.mass, com, inertia, True
    axes = np.eye(3)
    for i, name in enumerate(OBJECT_JOINTS):
        slide = i < 3
        limit = cfg.slide_range if slide else cfg.hinge_range[i - 3]
        body.add_joint(
            name=name, type=mujoco.mjtJoint.mjJNT_SLIDE if slide else mujoco.mjtJoint.mjJNT_HINGE,
            axis=axes[i % 3], pos=[obj.length, 0, 0], damping=[cfg.slide_damping if slide else cfg.hinge_damping, 0, 0],
            frictionloss=cfg.joint_friction, limited=mujoco.mjtLimited.mjLIMITED_TRUE, range=[-limit, limit],
        )  # fmt: skip
    for i, (hx, hy, hz, x, y, z, _) in enumerate(obj.boxes(grip)):
        body.add_geom(
            name=f"object_box{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz], pos=[x, y, z],
            contype=OBJECT_CONTYPE, conaffinity=FLOOR_CONTYPE | TERRAIN_CONTYPE, density=0, rgba=list(obj.rgba),
        )  # fmt: skip
    if cfg.object_meets_robot:
        _let_object_meet_robot(spec)
    for side, palm in zip((1.0, -1.0), PALM_BODIES, strict=True):
        spec.add_equality(
            name=f"grasp_{palm.split('_')[0]}", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=palm, name2="object", data=np.r_[0.0, side * grip, 0.0, np.zeros(9)],
            solref=[0.02, 1.0],
        )  # fmt: skip


def _let_object_meet_robot(spec: mujoco.MjSpec) -> None:
    """Robot geoms outside the forearm-and-hand subtrees take the object's type into their affinity."""
    holding = set()
    for root in HOLDING_BODIES:
        stack = [spec.body(root)]
        while stack:
            b = stack.pop()
            holding.add(b.name)
            stack.extend(b.bodies)
    for geom in spec.geoms:
        if geom.contype & ROBOT_CONTYPE and geom.parent.name not in holding:
            geom.conaffinity |= OBJECT_CONTYPE


def _set_weld_relpose(spec: mujoco.MjSpec, model: mujoco.MjModel, data: mujoco.MjData, torquescale: float) -> None:
    """Welds hold the palms where they are at the reset pose: relpose = pose of the object in the palm frame; the
    angular part weighs `torquescale`."""
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    for eq in spec.equalities:
        palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, eq.name1)
        # MuJoCo's weld compares relpose's position (in the palm frame) with the anchor point (in the
        # object frame), so the relpose position is that of the anchor, not of the object origin
        anchor = data.xpos[obj] + data.xmat[obj].reshape(3, 3) @ np.array(eq.data[:3])
        rel_pos = data.xmat[palm].reshape(3, 3).T @ (anchor - data.xpos[palm])
        inv, rel_quat = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(inv, data.xquat[palm])
        mujoco.mju_mulQuat(rel_quat, inv, data.xquat[obj])
        d = np.array(eq.data)
        d[3:6], d[6:10], d[10] = rel_pos, rel_quat, torquescale
        eq.data = d


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as err:
        raise ValueError(f"scene failed to compile: {err}") from None


def build_scene(cfg: SceneConfig | None = None) -> Scene:
    """Builds and compiles the scene; keyframe 0, "carry", is the reset state (robot in its carry pose, object in
    hand)."""
    cfg = cfg or SceneConfig()
    spec = _robot_spec(cfg)
    robot = _compile(spec)
    data = mujoco.MjData(robot)
    data.qpos[:] = _carry_qpos(robot)
    mujoco.mj_kinematics(robot, data)
    palms = np.array([data.site_xpos[mujoco.mj_name2id(robot, mujoco.mjtObj.mjOBJ_SITE, s)] for s in GRASP_SITES])
    end, grip = palms.mean(0), float(abs(palms[0, 1] - palms[1, 1]) / 2)
    _set_feet(spec, robot, cfg.foot_collider)
    grid = terrain_grid(cfg)
    _add_terrain(spec, cfg, grid)
    objects = resolve_objects(cfg.object) if cfg.object is not None else []
    if objects:
        _add_support_and_object(spec, cfg, objects[0], end, grip)
    model = _compile(spec)
    data = mujoco.MjData(model)
    data.qpos[:] = _carry_qpos(model)
    mujoco.mj_kinematics(model, data)
    if objects:
        _set_weld_relpose(spec, model, data, cfg.grasp_torquescale)
    spec.add_key(name=KEYFRAME, qpos=data.qpos.copy(), ctrl=data.qpos[7:36].copy())
    xml = spec.to_xml()
    if grid is not None and cfg.foot_collider == "spheres" and cfg.sole_contact == "planes":
        _add_sole_planes(spec)
    model = _compile(spec)
    boxes = np.stack([o.boxes(grip) for o in objects]) if objects else np.zeros((0, MAX_BOXES, 7))
    props = [np.r_[o.mass, np.concatenate(o.mass_properties(grip))] for o in objects]
    return Scene(
        model=model, xml=xml, config=cfg, objects=objects, grip=grip, robot_end=end,
        boxes=boxes, mass_props=np.array(props).reshape(-1, 7), grid=grid, sole_planes=_sole_plane_pairs(model),
    )  # fmt: skip
