"""rsl-rl training of the three COLA stages: WBC (PPO), residual teacher (PPO), student (distillation)."""
