"""The three stages (and the baselines) as rsl-rl runner configurations over the right env."""

import math
from dataclasses import dataclass

from cola_warp.tasks.config import CARRY_ONLY, STAGES, WBC_ONLY, RewardWeights, TaskConfig, stage_config

BASELINES = ("none", "vanilla_mlp", "explicit_goal", "transformer")
"""Teacher-stage baselines: vanilla_mlp, explicit_goal; student-stage baseline: transformer."""
LR_SCHEDULES = ("adaptive", "fixed")
"""PPO learning-rate schedules (rsl-rl's)."""
STUDENT_INITS = ("wbc", "random")
"""How a student MLP starts: as the teacher's stage-1 actor, or from random weights."""
HIDDEN = [512, 256, 128]


@dataclass(frozen=True)
class TrainArgs:
    """What the command line asks for."""

    stage: str = "wbc"
    """"wbc", "teacher" or "student"."""
    mode: str = "leader"
    """"follower" or "leader" (carry stages)."""
    object: str = "box"
    """Carried object or "mixed"."""
    terrain: str = "flat"
    """One of the scene's TERRAINS (the tiled ones train on the terrain curriculum, every stage)."""
    num_envs: int = 4096
    """Worlds on this device."""
    device: str = "cuda"
    """"cuda", "cuda:N" or "cpu"."""
    max_iterations: int = 1500
    """Total PPO / distillation iterations of the run (a resumed run stops at the same count)."""
    history: int | None = None
    """Observation history (default 10; 25 for the student)."""
    seed: int = 0
    """Seed of the env RNG and torch."""
    base: str | None = None
    """Checkpoint of the previous stage (WBC for the teacher, teacher for the student)."""
    baseline: str = "none"
    """"vanilla_mlp": PPO end-to-end from the WBC weights instead of the residual teacher."""
    save_interval: int = 50
    """Iterations between checkpoints."""
    steps_per_env: int = 24
    """Rollout length per iteration."""
    torch_compile: str | None = None
    """rsl-rl's torch_compile_mode (e.g. "max-autotune-no-cudagraphs"), or None."""
    tf32: bool = True
    """On CUDA, float32 matmuls on the TF32 tensor cores (the MLPs need no full-precision products)."""
    teacher_model: str | None = None
    """Student stage: the teacher's model class, read from its checkpoint."""
    learning_rate: float = 1e-3
    """PPO's (initial) learning rate; distillation's learning rate."""
    lr_schedule: str = "adaptive"
    """PPO: "adaptive" (rsl-rl's KL-driven rate, desired KL 0.01) or "fixed" (`learning_rate` throughout)."""
    max_seconds: float | None = None
    """Stop after the iteration that passes this many seconds of training and save it (wall-clock-limited jobs)."""
    reset_action_std: float | None = None
    """PPO, on resume: set the policy's action std to this on every joint (re-opens a converged policy's
    exploration, and takes back noise grown on joints that hardly matter); None keeps the checkpoint's."""
    student_init: str = "wbc"
    """Student (MLP): "wbc" starts it as the teacher's stage-1 actor on its newest frames (the residual teacher's
    base; a plain teacher's own weights), so distillation learns what the teacher adds; "random" from scratch."""
    max_action_std: float = 1.0
    """PPO: ceiling of every joint's action std (rsl-rl's std_range). Where a joint's torque is saturated every
    sampled action acts the same, so no return tells the entropy bonus to stop: uncapped (and with targets then
    clamped to the joint ranges), the ankle rolls' std grew to 7, and those stage-1 policies fell with their mean
    actions (what evaluation runs) while living with their noise."""
    teacher_reads_critic: bool = False
    """Teacher: its actor also reads the critic group (base velocity and height, the human's horizontal force on the
    object, foot contacts and air times), privileged like the object state. A resume from a teacher that did not
    read it starts those inputs at zero weight, so the policy goes on unchanged. Student: set by `build` from the
    teacher's checkpoint (the teacher is distilled on what it reads)."""
    gait_period: float = 0.0
    """The gait clock's period, s (the policy reads its phase; in stage 1 `--reward gait_contact=W` pays its
    schedule); 0: none. Stage 1 sets it (a resume from a stage 1 without one starts the clock's inputs at zero
    weight); a carry stage takes its base's (`build`)."""
    rewards: tuple[tuple[str, float], ...] = ()
    """(term, weight) pairs that replace the stage's reward weights (`RewardWeights` names), e.g.
    (("action_rate", -0.1),); recorded in the run's config.json. A resumed run takes this run's, not the old one's."""

    def __post_init__(self) -> None:
        for name in ("num_envs", "max_iterations", "save_interval", "steps_per_env"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.reset_action_std is not None and not self.reset_action_std > 0:
            raise ValueError(f"reset-action-std must be positive, got {self.reset_action_std}")
        if not self.max_action_std > 0:
            raise ValueError(f"max-action-std must be positive, got {self.max_action_std}")
        if self.reset_action_std is not None and self.reset_action_std > self.max_action_std:
            raise ValueError(f"reset-action-std {self.reset_action_std:g} is above max-action-std "
                             f"{self.max_action_std:g}")  # fmt: skip
        if self.reset_action_std is not None and self.stage == "student":
            raise ValueError("reset-action-std is for the PPO stages (the student is distilled, not explored)")
        if self.max_seconds is not None and not self.max_seconds > 0:
            raise ValueError(f"max-seconds must be positive, got {self.max_seconds}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning-rate must be positive, got {self.learning_rate}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown lr-schedule {self.lr_schedule!r}; choose one of {list(LR_SCHEDULES)}")
        if self.history is not None and self.history < 1:
            raise ValueError(f"history must be at least 1 frame, got {self.history}")
        if self.stage not in STAGES:
            raise ValueError(f"unknown stage {self.stage!r}; choose one of {list(STAGES)}")
        if self.baseline not in BASELINES:
            raise ValueError(f"unknown baseline {self.baseline!r}; choose one of {list(BASELINES)}")
        stage_of = {"vanilla_mlp": "teacher", "explicit_goal": "teacher", "transformer": "student"}
        if self.baseline != "none" and stage_of[self.baseline] != self.stage:
            raise ValueError(f"baseline {self.baseline!r} belongs to the {stage_of[self.baseline]} stage")
        if self.student_init not in STUDENT_INITS:
            raise ValueError(f"unknown student-init {self.student_init!r}; choose one of {list(STUDENT_INITS)}")
        if self.teacher_reads_critic and (self.stage == "wbc" or self.baseline == "vanilla_mlp"):
            who = "stage 1" if self.stage == "wbc" else "the vanilla MLP, which reads proprioception alone,"
            raise ValueError(f"teacher-reads-critic is for the privileged teacher; {who} has no such input")
        if not (math.isfinite(self.gait_period) and self.gait_period >= 0):
            raise ValueError(f"gait-period must be 0 (no clock) or a positive period in s, got {self.gait_period}")
        self._check_rewards()
        if self.stage != "wbc" and not self.base:
            prev = "a WBC" if self.stage == "teacher" else "a teacher"
            raise ValueError(f"stage {self.stage!r} needs --base: {prev} checkpoint")

    def _check_rewards(self) -> None:
        object.__setattr__(self, "rewards", tuple((str(n), float(w)) for n, w in self.rewards))  # JSON gives lists
        if self.rewards and self.stage == "student":
            raise ValueError("--reward is for the PPO stages (the student is distilled, it has no reward)")
        known = RewardWeights.names()
        off = CARRY_ONLY if self.stage == "wbc" else WBC_ONLY
        seen = set()
        for name, weight in self.rewards:
            if name not in known:
                raise ValueError(f"unknown reward term {name!r}; choose among {known}")
            if name in off:
                where = "stage 1 (it has no object)" if self.stage == "wbc" else "the carry env"
                raise ValueError(f"reward term {name!r} is off in {where}: its weight would change nothing")
            if name in seen:
                raise ValueError(f"reward term {name!r} is given twice")
            if not math.isfinite(weight):
                raise ValueError(f"reward weight of {name!r} must be finite, got {weight}")
            seen.add(name)

    @property
    def teacher_class(self) -> str:
        """The teacher model class a student distils (set by `build` from the teacher checkpoint)."""
        return self.teacher_model or "cola_warp.train.models.ResidualMLPModel"

    @property
    def history_len(self) -> int:
        """The history actually used."""
        return self.history or (25 if self.stage == "student" else 10)


def task_config(a: TrainArgs) -> TaskConfig:
    """The env of a stage: robot alone for WBC, the carry env otherwise, with `a.rewards` in place."""
    weights = RewardWeights(**dict(a.rewards))
    return stage_config(a.stage, a.object, a.terrain, a.mode, a.history_len, num_envs=a.num_envs, device=a.device,
                        seed=a.seed, rewards=weights, gait_period=a.gait_period)  # fmt: skip


def _actor(hidden: list[int], max_std: float) -> dict:
    return {"class_name": "rsl_rl.models.MLPModel", "hidden_dims": hidden, "activation": "elu",
            "obs_normalization": True,
            "distribution_cfg": {"class_name": "rsl_rl.modules.GaussianDistribution", "init_std": 0.5,
                                 "std_range": (1e-6, max_std)}}  # fmt: skip


def runner_config(a: TrainArgs) -> dict:
    """The rsl-rl train_cfg dict of a stage."""
    critic = {"class_name": "rsl_rl.models.MLPModel", "hidden_dims": HIDDEN, "activation": "elu",
              "obs_normalization": True}  # fmt: skip
    ppo = {"class_name": "rsl_rl.algorithms.PPO", "learning_rate": a.learning_rate, "num_learning_epochs": 5,
           "num_mini_batches": 4, "clip_param": 0.2, "gamma": 0.99, "lam": 0.95, "value_loss_coef": 1.0,
           "entropy_coef": 0.005, "max_grad_norm": 1.0, "use_clipped_value_loss": True, "schedule": a.lr_schedule,
           "desired_kl": 0.01}  # fmt: skip
    mlp_actor = _actor(HIDDEN, a.max_action_std)
    # check_for_nan off: the env resets and counts a diverged world itself and returns finite observations
    # and rewards (tested), so rsl-rl's per-step check would only add four host syncs per env step.
    cfg = {"num_steps_per_env": a.steps_per_env, "save_interval": a.save_interval, "run_name": a.stage,
           "check_for_nan": False, "torch_compile_mode": a.torch_compile}  # fmt: skip
    gait = ["gait"] if a.gait_period > 0 else []
    if a.stage == "wbc":
        cfg.update(algorithm=ppo, actor=mlp_actor, critic=critic,
                   obs_groups={"actor": ["policy", *gait], "critic": ["policy", "critic", *gait]})  # fmt: skip
    elif a.stage == "teacher":
        critic_groups = ["policy", "privileged", "critic", *gait]
        if a.baseline == "vanilla_mlp":
            actor, actor_groups = mlp_actor, ["policy", *gait]
        else:
            model = "GoalEstimationModel" if a.baseline == "explicit_goal" else "ResidualMLPModel"
            actor = mlp_actor | {"class_name": f"cola_warp.train.models.{model}", "base_checkpoint": a.base,
                                 "base_hidden_dims": HIDDEN} | ({"base_reads_gait": True} if gait else {})  # fmt: skip
            actor["distribution_cfg"] = actor["distribution_cfg"] | {"init_std": 0.3}
            actor_groups = ["policy", "privileged"] + (["critic"] if a.teacher_reads_critic else []) + gait
            critic = critic | {"class_name": "cola_warp.train.models.ResidualCriticModel", "base_checkpoint": a.base,
                               "base_groups": ("policy", "critic", *gait), "base_hidden_dims": HIDDEN}  # fmt: skip
        cfg.update(algorithm=ppo, actor=actor, critic=critic,
                   obs_groups={"actor": actor_groups, "critic": critic_groups})  # fmt: skip
    else:
        student = mlp_actor | {"distribution_cfg": {"class_name": "rsl_rl.modules.GaussianDistribution",
                                                    "init_std": 0.1}}  # fmt: skip
        if a.baseline == "transformer":
            student["class_name"] = "cola_warp.train.models.TransformerStudentModel"
        teacher = mlp_actor | {"class_name": a.teacher_class, "base_hidden_dims": HIDDEN}  # fmt: skip
        if gait and a.teacher_class != "rsl_rl.models.MLPModel":
            teacher["base_reads_gait"] = True
        teacher_groups = ["teacher_policy", "teacher_privileged"] + (["critic"] if a.teacher_reads_critic else [])
        cfg.update(algorithm={"class_name": "rsl_rl.algorithms.Distillation", "num_learning_epochs": 2,
                              "learning_rate": a.learning_rate, "gradient_length": 24, "max_grad_norm": 1.0,
                              "loss_type": "mse"},
                   student=student, teacher=teacher,
                   obs_groups={"student": ["policy", *gait], "teacher": teacher_groups + gait})  # fmt: skip
    return cfg
