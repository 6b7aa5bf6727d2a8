"""Carried objects: geometry, mass, the two ends and the randomization ranges.

Every object is up to `MAX_BOXES` boxes in its own frame: the origin is the robot-held end (midway
between the palms), +x points from the robot towards the human, z up; the human end is at
(length, 0, 0), where the support body holds it. All objects share one box layout so that one
MJWarp model can carry a different object (and size) in every world: per-world geometry is written
into the batched `geom_size` / `geom_pos` fields at reset.
"""

from dataclasses import dataclass

import numpy as np

MAX_BOXES = 5
"""Boxes per object; unused slots are shrunk to a point at the origin."""
CLEARANCE = 0.1
"""How far ahead of the palms the object's body starts (palm handles bridge the gap), m."""


@dataclass(frozen=True)
class ObjectSpec:
    """A carried object, described in its own frame (origin at the robot end, +x to the human)."""

    name: str
    """Identifier used on the command line and in configs."""
    mass: float
    """Default total mass, kg."""
    length: float
    """Distance from the robot end to the human end along +x, m."""
    width: float
    """Extent along y, m."""
    thickness: float
    """Bar or board thickness, m (the desk adds legs below its top)."""
    mass_range: tuple[float, float]
    """Multiplicative range of the per-world mass at reset."""
    size_range: tuple[float, float]
    """Multiplicative range of the per-world length at reset."""
    rgba: tuple[float, float, float, float]
    """Display colour."""

    def boxes(self, grip: float) -> np.ndarray:
        """(MAX_BOXES, 7) rows of half-size xyz, centre xyz and a stretch flag (1: scales with length)."""
        length, t, g = self.length, self.thickness, grip
        c = CLEARANCE  # the object body starts this far ahead of the palms, clear of the hips
        body = (length - c) / 2
        stubs = [(c / 2, t / 2, t / 2, c / 2, s * g, 0, 0) for s in (1, -1)]  # palm handles
        if self.name == "rod":
            rows = [(body, t / 2, t / 2, c + body, 0, 0, 1), (t / 2, g, t / 2, c, 0, 0, 0), *stubs]
        elif self.name == "box":
            rows = [(body, self.width / 2, t / 2, c + body, 0, -t / 2 + 0.05, 1), *stubs]
        elif self.name == "stretcher":
            rows = [
                (length / 2, t / 2, t / 2, length / 2, g, 0, 1),
                (length / 2, t / 2, t / 2, length / 2, -g, 0, 1),
                (length / 2 - 0.15, g, 0.005, length / 2, 0, 0, 1),
            ]
        elif self.name == "desk":
            leg = 0.35
            rows = [(body, self.width / 2, t / 2, c + body, 0, 0, 1)]
            for x in (c + 0.06, length - 0.06):
                for y in (self.width / 2 - 0.04, -self.width / 2 + 0.04):
                    rows.append((0.02, 0.02, leg / 2, x, y, -t / 2 - leg / 2, 0))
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
    "rod": ObjectSpec("rod", 3.0, 1.6, 0.04, 0.04, (0.7, 1.3), (0.85, 1.15), (0.6, 0.6, 0.65, 1.0)),
    "box": ObjectSpec("box", 8.0, 0.6, 0.5, 0.3, (0.75, 1.25), (0.85, 1.15), (0.8, 0.55, 0.25, 1.0)),
    "stretcher": ObjectSpec("stretcher", 11.0, 1.9, 0.5, 0.04, (0.8, 1.2), (0.9, 1.1), (0.2, 0.4, 0.7, 1.0)),
    "desk": ObjectSpec("desk", 10.0, 1.2, 0.6, 0.03, (0.8, 1.2), (0.85, 1.15), (0.55, 0.35, 0.2, 1.0)),
}
"""The four objects of the paper (rod 3 kg, box 8 kg, stretcher 11 kg, desk)."""


def resolve_objects(name: str) -> list[ObjectSpec]:
    """The objects a scene carries: one by name, or all four for "mixed" (one per world, in turn)."""
    if name == "mixed":
        return list(OBJECTS.values())
    if name not in OBJECTS:
        raise ValueError(f"unknown object {name!r}; choose one of {sorted(OBJECTS)} or 'mixed'")
    return [OBJECTS[name]]
