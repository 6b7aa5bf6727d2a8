"""Deterministic evaluation: the actor's mean on fixed seeds, measured from the env's own state."""
