"""Train a Stable-Baselines3 agent to find a queried object on the pose lattice, then score it beside greedy.

    pip install 'activescene[rl]'       # Stable-Baselines3 (scripts/setup.sh installs it)
    .venv/bin/python examples/train_sb3_seek.py --steps 3000      # a few minutes on 2 CPU cores

PPO learns on ``activescene/Seek-v0`` (a lattice train part, ``cpu-small-seek`` answering after every frame; the
Dict observation of the frame and the query, ``MultiInputPolicy``), four environments through Stable-Baselines3's
own vectorisation (``make_vec_env``: one scene model, shared). Then it plays the same val episodes (scene, start
view, query) as ``activescene evaluate-active --task seek``, pinned through ``reset(options=...)``, and its success
after each frame is printed beside the bundled learned view scorer's (``greedy``) and information gain's on those
episodes (their odometry errors are drawn by the evaluation, the agent's by the environment). A few thousand steps
teach PPO from pixels little; the point is the plumbing: any agent that maps the observation to a move can be
scored on the benchmark's episodes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from activescene.active.greedy_store import find_scorer, load_scorer
from activescene.active.lattice import load_scenes
from activescene.active.seek_env import SeekEnv
from activescene.active.tasks import Recognition, seek_episodes
from activescene.evaluate.lattice import evaluate_lattice
from activescene.query import load_model


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="cpu-small-seek", help="the scene model that answers the query")
    parser.add_argument("--train", type=Path, default=Path("data/cluttered/cluttered/train"))
    parser.add_argument("--eval", type=Path, default=Path("data/cluttered/cluttered/val"), help="a val part")
    parser.add_argument("--steps", type=int, default=3000, help="environment steps of training")
    parser.add_argument("--envs", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="save the agent here (a .zip)")
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    model = load_model(args.model)
    env = make_vec_env(lambda: SeekEnv(args.train, model, cache_scenes=True), n_envs=args.envs, seed=args.seed)
    agent = PPO(
        "MultiInputPolicy", env, n_steps=48, batch_size=96, n_epochs=4, learning_rate=3e-4, seed=args.seed, verbose=1
    )
    agent.learn(total_timesteps=args.steps, progress_bar=False)
    if args.out:
        agent.save(args.out)

    scenes, _ = load_scenes(args.eval, args.episodes, Recognition(), keep_frames=False)
    episodes = seek_episodes([s.meta for s in scenes], args.episodes, args.seed)  # evaluate-active's episodes
    play = SeekEnv(args.eval, model)
    curves = []
    for e in episodes:
        obs, info = play.reset(
            seed=args.seed, options={"scene": e.scene, "start": e.start, "query": (e.shape, e.colour)}
        )
        curve = [info["success"]]
        for _ in range(play.frames - 1):
            obs, _, _, _, info = play.step(int(agent.predict(obs, deterministic=True)[0]))
            curve.append(info["success"])
        curves.append(curve)
    play.close()
    found = find_scorer(args.model, "seek")
    scorer = load_scorer(found, "seek", model_for=args.model)[0] if found else None
    policies = ("greedy", "info-gain") if scorer else ("info-gain",)
    others = evaluate_lattice(
        model, args.eval, "seek", args.episodes, policies=policies, seed=args.seed, reference=None, scorer=scorer
    )["policies"]
    print(f"\nseek success after each frame, {args.episodes} episodes of {args.eval}:")
    print("frame        " + " ".join(f"{f:>5d}" for f in range(1, len(curves[0]) + 1)))
    print("PPO agent    " + " ".join(f"{v:5.3f}" for v in np.mean(curves, axis=0)))
    for name, s in others.items():
        print(f"{name:<12} " + " ".join(f"{v:5.3f}" for v in np.asarray(s["mean"])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
