"""Warp kernels of the task: one concern a file, one world per thread, no allocation inside."""
