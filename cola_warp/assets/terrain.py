"""Tiled terrain shared by all worlds: one MuJoCo heightfield of square tiles, a row per difficulty level and a
column per tile type (flat, pyramid slopes, rough ground, waves), each world spawning on the centre platform of
its own tile. MJWarp 4.0 collides a heightfield with spheres, capsules, boxes and the other convex primitives
(its convex pipeline, per heightfield prism under the geom), which covers every collision geom of the G1 and the
objects; the scene lets only the feet and the object meet it (`scene.py`)."""

from dataclasses import dataclass

import mujoco
import numpy as np

TILE_TYPES = ("flat", "pyramid", "rough", "waves")
"""The tile types, in column order."""
MAX_SLOPE = 0.4
"""Pyramid slope at the hardest level, rad."""
PLATFORM = 1.0
"""Half-size of the flat spawn platform at every tile's centre, m."""


@dataclass(frozen=True)
class TerrainGrid:
    """Heights of the whole terrain on a regular grid (row = y, column = x) and its tile layout."""

    heights: np.ndarray
    """(nrow, ncol) ground heights, m; sample (r, c) lies at origin + (c, r) * resolution."""
    origin: tuple[float, float]
    """World (x, y) of sample (0, 0), m."""
    resolution: float
    """Grid spacing, m."""
    tile_size: float
    """Edge of a square tile, m."""
    levels: int
    """Rows of tiles (difficulty 0 .. levels - 1)."""
    types: tuple[str, ...]
    """Tile type of each column of tiles."""

    def tile_center(self, level: int, column: int) -> np.ndarray:
        """World (x, y) of a tile's centre."""
        return np.array(
            [self.origin[0] + (column + 0.5) * self.tile_size, self.origin[1] + (level + 0.5) * self.tile_size]
        )

    def height_at(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Ground height, m, as MuJoCo's heightfield has it: each cell two triangles split along the diagonal from
        sample (r, c) to (r + 1, c + 1) (the kernels' `ground_height` does the same)."""
        u = (np.asarray(x) - self.origin[0]) / self.resolution
        v = (np.asarray(y) - self.origin[1]) / self.resolution
        nrow, ncol = self.heights.shape
        c0 = np.clip(np.floor(u).astype(int), 0, ncol - 2)
        r0 = np.clip(np.floor(v).astype(int), 0, nrow - 2)
        fu, fv = np.clip(u - c0, 0, 1), np.clip(v - r0, 0, 1)
        h = self.heights
        h00, h10, h01, h11 = h[r0, c0], h[r0, c0 + 1], h[r0 + 1, c0], h[r0 + 1, c0 + 1]
        lower = h00 + fu * (h10 - h00) + fv * (h11 - h10)
        upper = h00 + fv * (h01 - h00) + fu * (h11 - h01)
        return np.where(fu >= fv, lower, upper)


def tile_heights(kind: str, difficulty: float, samples: int, resolution: float, rng: np.random.Generator) -> np.ndarray:
    """(samples, samples) heights of one tile (0 on its border, so tiles join; flat on the centre platform)."""
    half = (samples - 1) * resolution / 2
    x = np.linspace(-half, half, samples)
    xx, yy = np.meshgrid(x, x)
    edge = np.maximum(np.abs(xx), np.abs(yy))
    on_platform = edge <= PLATFORM
    if kind == "flat":
        return np.zeros_like(xx)
    if kind == "pyramid":
        rise = np.tan(MAX_SLOPE * difficulty) * (half - np.maximum(edge, PLATFORM))
        return rise
    if kind == "rough":
        h = rng.uniform(-1.0, 1.0, xx.shape) * (0.01 + 0.05 * difficulty)
    elif kind == "waves":
        h = (0.02 + 0.1 * difficulty) * np.sin(2 * np.pi * xx / 2.0) * np.sin(2 * np.pi * yy / 2.0)
    else:
        raise ValueError(f"unknown tile type {kind!r}; choose one of {list(TILE_TYPES)}")
    h[on_platform] = 0.0
    h *= np.clip((half - edge) / 0.5, 0.0, 1.0)  # fade to 0 over the last half metre: tiles join
    return h


def build_grid(types: tuple[str, ...], levels: int, tile_size: float, resolution: float, seed: int) -> TerrainGrid:
    """All tiles: level l (row) has difficulty l / (levels - 1), type by column; tile (0, 0) centred on the world
    origin, where the keyframe stands."""
    samples = int(round(tile_size / resolution))
    rng = np.random.default_rng(seed)
    nrow, ncol = levels * samples + 1, len(types) * samples + 1
    heights = np.zeros((nrow, ncol))
    for level in range(levels):
        difficulty = level / max(levels - 1, 1)
        for column, kind in enumerate(types):
            tile = tile_heights(kind, difficulty, samples + 1, resolution, rng)
            r, c = level * samples, column * samples
            heights[r : r + samples + 1, c : c + samples + 1] = tile
    origin = (-tile_size / 2, -tile_size / 2)  # the keyframe's root (the world origin) is on tile (0, 0)'s centre
    return TerrainGrid(heights, origin, resolution, tile_size, levels, types)


def add_heightfield(spec: mujoco.MjSpec, grid: TerrainGrid, contype: int) -> None:
    """The grid as a MuJoCo heightfield geom (its data normalized to 0..1 over the height range, placed so that
    sample heights are world heights)."""
    h = grid.heights
    low, span = float(h.min()), max(float(np.ptp(h)), 1e-3)
    nrow, ncol = h.shape
    rx, ry = (ncol - 1) * grid.resolution / 2, (nrow - 1) * grid.resolution / 2
    spec.add_hfield(name="terrain", size=[rx, ry, span, 0.1], nrow=nrow, ncol=ncol,
                    userdata=((h - low) / span).ravel().tolist())  # fmt: skip
    centre = [grid.origin[0] + rx, grid.origin[1] + ry, low]
    spec.worldbody.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=centre,
                            contype=contype, conaffinity=0, rgba=[0.6, 0.62, 0.58, 1])  # fmt: skip
