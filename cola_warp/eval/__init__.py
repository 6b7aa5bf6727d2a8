"""Deterministic evaluation: the actor's mean on fixed seeds, measured from the env's own state."""


def control_steps(seconds: float, dt: float) -> int:
    """`seconds` of rollout as a count of control steps of `dt`; at least one, since a shorter rollout measures
    nothing (its table would read zeros)."""
    steps = int(round(seconds / dt))
    if steps < 1:
        raise ValueError(f"a rollout of {seconds:g} s is shorter than one control step ({dt:g} s)")
    return steps
