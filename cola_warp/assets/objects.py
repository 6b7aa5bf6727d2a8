"""Carried objects: geometry, mass, the two ends and the randomization ranges.

Every object is up to `MAX_BOXES` boxes in its own frame: the origin is the robot-held end (midway
between the palms' grasp points), +x points from the robot towards the human, z up; the human end is at
(length, 0, 0), where the support body holds it. All objects share one box layout so that one
MJWarp model can carry a different object (and size) in every world: per-world geometry is written
into the batched `geom_size` / `geom_pos` fields at reset.
"""

from dataclasses import dataclass

import numpy as np

MAX_BOXES = 5
"""Boxes per object; unused slots are shrunk to a point at the origin."""
OVERHANG = 0.08
"""How far the box, stretcher poles and desk reach past each grasp point along the object, m."""
PALM_GAP = 0.025
"""How far inside the grasp points the sides of what the palms squeeze lie (the rubber hands' thickness), m."""


@dataclass(frozen=True)
class ObjectSpec:
    """A carried object, described in its own frame (origin at the robot end, +x to the human)."""

    name: str
    """Identifier used on the command line and in configs."""
    mass: float
    """Default total mass, kg."""
    length: float
    """Distance from the robot's grasp to the human's along +x, m."""
    height: float
    """Extent along z of the box, of the desk's legs; bar or pole thickness otherwise, m."""
    mass_range: tuple[float, float]
    """Multiplicative range of the per-world mass at reset."""
    size_range: tuple[float, float]
    """Multiplicative range of the per-world length at reset."""
    rgba: tuple[float, float, float, float]
    """Display colour."""

    def boxes(self, grip: float) -> np.ndarray:
        """(MAX_BOXES, 7) rows of half-size xyz, centre xyz and a stretch flag (1: scales with length).

        `grip` is half the distance between the palms' grasp points: the palms face each other there, so
        the box and the desk top are squeezed at their sides, the rod by a cross-bar and the stretcher by
        its poles, each ending at the grasp points."""
        length, h, g, o = self.length, self.height, grip, OVERHANG
        half = length / 2
        if self.name == "rod":
            rows = [(half, h / 2, h / 2, half, 0, 0, 1), (h / 2, g, h / 2, 0, 0, 0, 0)]
        elif self.name == "box":
            rows = [(half + o, g - PALM_GAP, h / 2, half, 0, 0, 1)]
        elif self.name == "stretcher":
            pole = 0.02
            rows = [(half + o, pole, pole, half, s * g, 0, 1) for s in (1, -1)]
            rows.append((half - 0.25, g, 0.005, half, 0, 0, 1))  # the canvas between the poles
        elif self.name == "desk":
            top, width, under = 0.03, 0.25, 0.04  # the top lies just under the palms, which hold its edges
            rows = [(half + o, width, top / 2, half, 0, -under - top / 2, 1)]
            for x in (-o + 0.03, length + o - 0.03):
                for y in (width - 0.03, -width + 0.03):
                    rows.append((0.02, 0.02, h / 2, x, y, -under - top - h / 2, 0))
        else:
            raise ValueError(f"no box layout for object {self.name!r}")
        out = np.zeros((MAX_BOXES, 7))
        out[:, :3] = 1e-3  # unused slots: a point at the origin
        out[: len(rows)] = rows
        return out

    def mass_properties(self, grip: float) -> tuple[np.ndarray, np.ndarray]:
        """Centre of mass (3,) and diagonal inertia about it (3,) at the default mass and length."""
        b = self.boxes(grip)
        vol = 8 * b[:, 0] * b[:, 1] * b[:, 2]
        m = self.mass * vol / vol.sum()
        com = (m[:, None] * b[:, 3:6]).sum(0) / self.mass
        inertia = np.zeros(3)
        for mi, (hx, hy, hz, x, y, z, _) in zip(m, b, strict=True):
            d = np.array([x, y, z]) - com
            box = mi / 3 * np.array([hy**2 + hz**2, hx**2 + hz**2, hx**2 + hy**2])
            inertia += box + mi * (d @ d - d**2)
        return com, inertia


OBJECTS: dict[str, ObjectSpec] = {
    "rod": ObjectSpec("rod", 3.0, 1.6, 0.04, (0.7, 1.3), (0.85, 1.15), (0.6, 0.6, 0.65, 1.0)),
    "box": ObjectSpec("box", 8.0, 0.6, 0.3, (0.75, 1.25), (0.85, 1.15), (0.8, 0.55, 0.25, 1.0)),
    "stretcher": ObjectSpec("stretcher", 11.0, 1.9, 0.04, (0.8, 1.2), (0.9, 1.1), (0.2, 0.4, 0.7, 1.0)),
    "desk": ObjectSpec("desk", 10.0, 1.2, 0.35, (0.8, 1.2), (0.85, 1.15), (0.55, 0.35, 0.2, 1.0)),
}
"""The four objects of the paper (rod 3 kg, box 8 kg, stretcher 11 kg, desk)."""


def resolve_objects(name: str) -> list[ObjectSpec]:
    """The objects a scene carries: one by name, or all four for "mixed" (one per world, in turn)."""
    if name == "mixed":
        return list(OBJECTS.values())
    if name not in OBJECTS:
        raise ValueError(f"unknown object {name!r}; choose one of {sorted(OBJECTS)} or 'mixed'")
    return [OBJECTS[name]]
