"""One logged frame: every tensor the viewer needs, gathered on the device and copied to the host in one batch."""

from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from cola_warp.tasks import ColaEnv


@dataclass(frozen=True)
class Field:
    """A named slice of the packed frame, reshaped to `shape` per world."""

    name: str
    shape: tuple[int, ...]

    @property
    def width(self) -> int:
        """Floats per world."""
        return int(np.prod(self.shape))


class FrameGatherer:
    """Packs the per-world state of the logged worlds into one tensor and copies it to the host at once."""

    def __init__(self, env: ColaEnv, world_ids: list[int]):
        self.env = env
        self.world_ids = list(world_ids)
        self.index = torch.as_tensor(self.world_ids, dtype=torch.long, device=env.torch_device)
        n = env.num_envs
        self._geom_size = wp.to_torch(env.world.model.geom_size)  # (N, ngeom, 3) when batched, else (1, ngeom, 3)
        self._no_wrench = torch.zeros(n, 6, device=env.torch_device)
        sources = self._sources()
        self.fields = [Field(name, tuple(t.shape[1:])) for name, t in sources.items()]

    def _sources(self) -> dict[str, torch.Tensor]:
        """Name -> (num_envs, ...) device tensor; views, so they always show the current state."""
        env, w = self.env, self.env.world
        n = env.num_envs
        sb = env.support_body
        return {
            "geom_xpos": w.geom_xpos,
            "geom_xmat": w.geom_xmat.reshape(n, -1, 3, 3),
            "geom_size": self._geom_size.expand(n, -1, -1),
            "root_pos": w.qpos[:, 0:3],
            "root_quat": w.qpos[:, 3:7],
            "goal": env.t_goal,
            "applied": env.t_applied,
            "robot_end": env.t_carry_robot_end,
            "human_end": env.t_carry_human_end,
            "obj_vel": env.t_carry_com_vel,
            "base_vel": env.t_robot_lin_vel,
            "base_yaw_rate": env.t_robot_ang_vel[:, 2:3],
            "support_vel": env.t_carry_support_vel,
            "support_yaw_rate": env.t_carry_support_yaw_rate[:, None],
            "force": env.t_carry_force,
            "terms": env.t_terms,
            "support_wrench": w.xfrc_applied[:, sb] if sb >= 0 else self._no_wrench,
        }

    def gather(self) -> dict[str, np.ndarray]:
        """Current state of the logged worlds: name -> (len(world_ids), ...) host array (one device copy)."""
        parts = [t.index_select(0, self.index).reshape(len(self.world_ids), -1) for t in self._sources().values()]
        packed = torch.cat(parts, dim=1).to(torch.float32).cpu().numpy()
        out, col = {}, 0
        for f in self.fields:
            out[f.name] = packed[:, col : col + f.width].reshape(len(self.world_ids), *f.shape)
            col += f.width
        return out
