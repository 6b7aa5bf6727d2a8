"""What the simulated human's horizontal force is made of, per policy, in the carry table's scenarios.

Per step of every alive world (the steps `eval carry` averages Avg E.F. over, so `force` repeats its number):
- force: |F|, the horizontal force the human's support body puts on the object (Avg E.F.);
- integral, proportional: the human velocity PID's integral force |k_i ∫e| (capped) and P force |k_p e|;
- saturated: the share of steps its integral sits at its cap (above 95 % of it);
- along_intent: the integral force along the way the human means to walk, on the steps it means to walk
  (positive: the human pushes the pair on; negative: it holds it back);
- inertia: |m a| of the object (a from its centre of mass's velocity, policy step to policy step);
- robot: |m a - F|, the robot's horizontal force on the object.
Means over scenarios, then mean ± standard deviation over seeds.

`--intent-command NAME` gives a stage-1 policy or a leader student the human's intended velocity (v_applied, into
the robot's heading frame; and its yaw rate) in its command in place of the goal: the policy told, each step,
exactly what the human means.

    git show 0401844:cola_warp/policies/wbc.onnx > wbc_14698.onnx   # the Locomotion baseline's stage 1
    python tools/human_force.py --policy cola_l=cola_warp/policies/student_leader.onnx \
      --policy loco=wbc_14698.onnx --policy loco_intent=wbc_14698.onnx --intent-command loco_intent
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from cola_warp.assets.objects import OBJECTS
from cola_warp.eval.carry import WALKING_INTENT, Scenario, carry_env, env_stage
from cola_warp.eval.wbc import heading_velocity
from cola_warp.kernels.observations import POLICY_FRAME
from cola_warp.kernels.support import VEL_KI, VEL_KP
from cola_warp.tasks.env import ColaEnv
from cola_warp.viz.policy import Policy, checkpoint_layout, load_policy

STEP_TERMS = ("force", "integral", "proportional", "saturated", "inertia", "robot")
"""The terms averaged over every alive step; along_intent is over the alive steps where the human means to walk."""
TERMS = (*STEP_TERMS[:4], "along_intent", *STEP_TERMS[4:])
SATURATED = 0.95
"""An integral force above this share of its cap counts as saturated."""


def intent_command(env: ColaEnv, policy: Policy, history: int) -> Policy:
    """`policy` (reading `history` policy frames, then the command) with the human's intended velocity as its
    command."""
    offset = history * POLICY_FRAME

    def act(obs):
        cmd = obs["policy"]
        cmd[:, offset : offset + 2] = heading_velocity(env, env.t_applied[:, :2])
        cmd[:, offset + 2] = env.t_applied[:, 2]
        return policy(obs)

    return act


@torch.inference_mode()
def force_terms(env: ColaEnv, policy: Policy, seconds: float) -> dict[str, float]:
    """One rollout from a fresh reset: each of `TERMS`, averaged over alive steps."""
    obs = env.reset()
    dev, n = env.torch_device, env.num_envs
    cap = env.cfg.support.integral_cap
    alive = torch.ones(n, dtype=torch.bool, device=dev)
    sums, count = torch.zeros(len(STEP_TERMS), device=dev), torch.zeros((), device=dev)
    along, walking = torch.zeros((), device=dev), torch.zeros((), device=dev)
    prev_vel = env.t_carry_com_vel[:, :2].clone()
    for _ in range(env.rollout_steps(seconds)):
        obs, _, done, _ = env.step(policy(obs))
        ended = done.bool() & ~env.t_truncated.bool() & alive
        alive &= ~ended
        live = alive & ~done.bool()
        vel = env.t_carry_com_vel[:, :2].clone()
        inertia = env.t_obj_mass[:, None] * (vel - prev_vel) / env.dt
        prev_vel = vel
        force = env.t_carry_force[:, :2]
        integral = env.t_gains[:, VEL_KI, None] * env.t_support_integ
        integral_norm = integral.norm(dim=1).clamp(max=cap)
        error = env.t_support_vel_ref - env.t_carry_support_vel[:, :2]
        intent = env.t_applied[:, :2]
        speed = intent.norm(dim=1)
        terms = torch.stack([force.norm(dim=1), integral_norm, env.t_gains[:, VEL_KP] * error.norm(dim=1),
                             (integral_norm > SATURATED * cap).float(), inertia.norm(dim=1),
                             (inertia - force).norm(dim=1)])  # fmt: skip
        sums += (terms * live).sum(dim=1)
        count += live.sum()
        walks = live & (speed >= WALKING_INTENT)
        along += ((integral * intent).sum(dim=1) / speed.clamp(min=1e-6) * walks).sum()
        walking += walks.sum()
    out = dict(zip(STEP_TERMS, (sums / count.clamp(min=1)).tolist(), strict=True))
    out["along_intent"] = float(along / walking) if walking > 0 else float("nan")
    return {t: out[t] for t in TERMS}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", action="append", required=True, metavar="NAME=PATH",
                        help="a policy to measure (ONNX export or checkpoint); repeat for more")  # fmt: skip
    parser.add_argument("--intent-command", action="append", default=[], metavar="NAME",
                        help="a stage-1 policy or leader student to command with the human's intent")  # fmt: skip
    parser.add_argument("--mode", default="leader", choices=("leader", "follower"))
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    specs = [spec.split("=", 1) for spec in args.policy]
    for spec in specs:
        if len(spec) != 2 or not Path(spec[1]).is_file():
            parser.error(f"--policy {'='.join(spec)}: want NAME=PATH, PATH an ONNX export or checkpoint")
    policies = dict(specs)
    layouts = {name: checkpoint_layout(path) or {} for name, path in policies.items()}
    for name in args.intent_command:
        if name not in policies:
            parser.error(f"--intent-command {name}: no --policy of that name")
        layout = layouts[name]
        if not (layout.get("stage") == "wbc" or (layout.get("stage") == "student" and layout.get("mode") == "leader")):
            parser.error(f"--intent-command {name}: {policies[name]} is neither a stage-1 policy nor a leader student "
                         "(the policies whose command holds the goal's velocity)")  # fmt: skip

    print("| policy | " + " | ".join(TERMS) + " |\n|" + "---|" * (len(TERMS) + 1))
    for name, path in policies.items():
        layout = layouts[name]
        stage = env_stage(layout.get("stage", "student"))
        per_seed = []
        for seed in args.seeds:
            runs = []
            for obj in args.objects:
                env = carry_env(Scenario(obj, args.mode, "flat", "nominal"), stage, args.num_envs, "cpu", seed,
                                layout.get("history"))  # fmt: skip
                policy = load_policy(path, env, stage)[0]
                if name in args.intent_command:
                    policy = intent_command(env, policy, layout["history"])
                runs.append(force_terms(env, policy, args.seconds))
            per_seed.append([np.mean([r[t] for r in runs]) for t in TERMS])
        mean, std = np.mean(per_seed, axis=0), np.std(per_seed, axis=0)
        print(f"| {name} | " + " | ".join(f"{m:.2f} ± {s:.2f}" for m, s in zip(mean, std, strict=True)) + " |",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
