"""The terrain curriculum: each world spawns on the centre platform of its tile (its level's row, its own
column), and at the end of an episode its level moves up when the robot walked off its tile's half-width and
down when it covered less than half of what its commands asked."""

import warp as wp

from cola_warp.kernels.commands import uniform
from cola_warp.kernels.common import Ground, ground_height

wp.set_module_options({"enable_backward": False})


@wp.struct
class Tiles:
    """The tile layout of a tiled ground."""

    origin: wp.vec2
    """World (x, y) of the terrain's corner (tile (0, 0)'s corner)."""
    size: float
    """Tile edge, m."""
    levels: int
    """Rows of tiles."""
    columns: int
    """Columns of tiles."""


@wp.func
def tile_center(tiles: Tiles, level: int, column: int) -> wp.vec2:
    return wp.vec2(tiles.origin[0] + (float(column) + 0.5) * tiles.size,
                   tiles.origin[1] + (float(level) + 0.5) * tiles.size)  # fmt: skip


@wp.kernel
def place_on_tiles(
    mask: wp.array[wp.int32],
    tiles: Tiles,
    ground: Ground,
    level: wp.array[int],
    support_adr: int,
    qpos: wp.array2d[float],
    height_ref: wp.array[float],
):
    """Moves a reset world (drawn about the origin) onto its tile, the robot's feet on the platform's ground; in
    the carry env (support_adr >= 0) the human's support body and its height reference move with it."""
    w = wp.tid()
    if mask[w] == 0:
        return
    c = tile_center(tiles, level[w], w % tiles.columns)
    dz = ground_height(ground, c[0], c[1])
    qpos[w, 0] = qpos[w, 0] + c[0]
    qpos[w, 1] = qpos[w, 1] + c[1]
    qpos[w, 2] = qpos[w, 2] + dz
    if support_adr >= 0:
        qpos[w, support_adr] = qpos[w, support_adr] + c[0]
        qpos[w, support_adr + 1] = qpos[w, support_adr + 1] + c[1]
        qpos[w, support_adr + 2] = qpos[w, support_adr + 2] + dz
        height_ref[w] = height_ref[w] + dz


@wp.kernel
def update_levels(
    done: wp.array[wp.int32],
    rng: wp.array[wp.uint32],
    tiles: Tiles,
    qpos: wp.array2d[float],
    goal: wp.array2d[float],
    steps: wp.array[int],
    start_step: wp.array[int],
    dt: float,
    level: wp.array[int],
):
    """At an episode's end: up a level past half a tile from the centre, down below half the commanded distance
    (speed x the episode's time); a world that passes the hardest level draws a random one. An episode begun at a
    random step (`start_step` > 0: the first after a start or a resume) keeps its level: cut short, it says little
    of the level, and half of what it was asked for includes the second a robot needs to get going, so such
    episodes mostly moved worlds down (0.10-0.14 of the mean level after each resume, with no falls)."""
    w = wp.tid()
    if done[w] == 0 or start_step[w] > 0:
        return
    c = tile_center(tiles, level[w], w % tiles.columns)
    walked = wp.length(wp.vec2(qpos[w, 0] - c[0], qpos[w, 1] - c[1]))
    asked = wp.length(wp.vec2(goal[w, 0], goal[w, 1])) * float(steps[w]) * dt
    lv = level[w]
    if walked > 0.5 * tiles.size:
        lv = lv + 1
    elif walked < 0.5 * asked:
        lv = lv - 1
    if lv >= tiles.levels:
        lv = wp.min(int(uniform(rng, w, 0.0, float(tiles.levels))), tiles.levels - 1)
    level[w] = wp.max(lv, 0)


@wp.kernel
def mean_level(level: wp.array[int], out: wp.array[float]):
    """out[0] += level / n over the worlds (out zeroed first)."""
    w = wp.tid()
    wp.atomic_add(out, 0, float(level[w]) / float(level.shape[0]))
