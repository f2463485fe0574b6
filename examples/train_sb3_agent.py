"""Train a Stable-Baselines3 agent on where to look next, then score it on evaluate-active's episodes.

    pip install 'activescene[rl]'       # Stable-Baselines3 (scripts/setup.sh installs it)
    .venv/bin/python examples/train_sb3_agent.py --steps 4000       # a few minutes on 2 CPU cores

PPO learns on ``data/cpu-small/occluded/train`` through the batched environment
(16 episodes, one model call per step; ``activescene.active.sb3``), watching the
map as the current view sees it (``observation="map"``) and rewarded by the gain
in enumerate success (``reward="success"``). Then it watches the same val
episodes (scenes, start views) as ``activescene evaluate-active``, and its
success after each frame is printed beside static +5's and the bundled learned
policy's on those episodes. A few thousand steps teach PPO little; the point is
the plumbing: any Stable-Baselines3 algorithm, and any other agent with an
``act(observations, infos)``, can be scored exactly as the built-in policies are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO

from activescene.active.sb3 import ActiveViewVecEnv
from activescene.evaluate.active import evaluate_active, run_agent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small-active", help="the scene model the agent looks for")
    parser.add_argument("--train", type=Path, default=Path("data/cpu-small/occluded/train"))
    parser.add_argument("--eval", type=Path, default=Path("data/cpu-small/occluded/val"), help="a val part")
    parser.add_argument("--steps", type=int, default=4000, help="environment steps of training")
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="save the agent here (a .zip)")
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    env = ActiveViewVecEnv(
        args.train, args.model, num_envs=args.envs, observation="map", reward="success", seed=args.seed
    )
    agent = PPO("MlpPolicy", env, n_steps=64, batch_size=256, n_epochs=4, learning_rate=3e-4, seed=args.seed, verbose=1)
    agent.learn(total_timesteps=args.steps, progress_bar=False)
    if args.out:
        agent.save(args.out)

    def act(observations, infos):
        return agent.predict(observations, deterministic=True)[0]

    success = run_agent(act, args.eval, args.model, episodes=args.episodes, observation="map", seed=args.seed)
    baselines = evaluate_active(
        args.model, args.eval, episodes=args.episodes, policies=("greedy", "static+5"), seed=args.seed, reference=None
    )["policies"]
    print(f"\nenumeration success after each frame, {args.episodes} episodes of {args.eval}:")
    print("frame        " + " ".join(f"{f:>5d}" for f in range(1, success.shape[1] + 1)))
    print("PPO agent    " + " ".join(f"{v:5.3f}" for v in success.mean(0)))
    for name, s in baselines.items():
        print(f"{name:<12} " + " ".join(f"{v:5.3f}" for v in np.asarray(s["mean"])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
