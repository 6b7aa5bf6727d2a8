"""Shared fixtures: scenes and envs are built once per session (the first build compiles warp kernels)."""

import mujoco
import numpy as np
import pytest
import torch

from cola_warp.assets.scene import FOOT_BODIES, SceneConfig, build_scene
from cola_warp.tasks.config import CommandConfig, RandomizationConfig, ResetConfig, carry_config
from cola_warp.tasks.env import ColaEnv

OBJECT_NAMES = ("rod", "box", "stretcher", "desk")


@pytest.fixture(scope="session")
def scenes():
    """One compiled scene per object (built lazily, cached)."""
    cache = {}

    def get(obj):
        if obj not in cache:
            cache[obj] = build_scene(SceneConfig(object=obj))
        return cache[obj]

    return get


def hold_commands(height: float) -> CommandConfig:
    """Zero velocities, the support height fixed at the given height."""
    return CommandConfig(vx=(0.0, 0.0), vy=(0.0, 0.0), wz=(0.0, 0.0), height=(height, height), applied_noise=0.0)


def make_env(obj="box", num_envs=2, scene=None, **overrides):
    """A deterministic carry env (no joint noise, default object, nominal physics) holding still."""
    if scene is None:
        scene = build_scene(SceneConfig(object=obj))
    overrides.setdefault("resets", ResetConfig(joint_noise=0.0, randomize_object=False))
    overrides.setdefault("randomization", RandomizationConfig.off())
    overrides.setdefault("commands", hold_commands(float(scene.robot_end[2])))
    return ColaEnv(carry_config(obj, num_envs=num_envs, **overrides), scene=scene)


@pytest.fixture(scope="session")
def box_env(scenes):
    """A 2-world box env for behaviour tests (callers reset it first)."""
    return make_env("box", scene=scenes("box"))


@pytest.fixture
def zeros():
    def z(n):
        return torch.zeros(n, 29)

    return z


def flat_ground(device: str = "cpu"):
    """The kernels' Ground struct for flat ground at z = 0."""
    return ramp_ground(0.0, 0.0, device)


def ramp_ground(start: float, tan: float, device: str = "cpu"):
    """The kernels' Ground struct for the slope terrain: flat, rising along +x from `start` with gradient `tan`."""
    from cola_warp.kernels.common import make_ground

    return make_ground(None, start, tan, device)


def lowest_point(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> float:
    """Lowest z of a box (its corners) or capsule (its end spheres)."""
    rot, size = d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * size
        return float((d.geom_xpos[g] + corners @ rot.T)[:, 2].min())
    ends = d.geom_xpos[g] + np.outer([-1, 1], rot[:, 2] * size[1])
    return float(ends[:, 2].min() - size[0])


def foot_geoms(m: mujoco.MjModel) -> list[int]:
    """The colliding geoms of the feet (sole boxes or capsules)."""
    foot_bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in FOOT_BODIES]
    return [g for g in range(m.ngeom) if m.geom_bodyid[g] in foot_bodies and m.geom_contype[g]]
