"""Steps per second of the active-vision environments: one ``ActiveView-v0`` against the vector environment.

In one run, on the same data and model: a single ``ActiveView-v0`` stepped with
random moves, and ``ActiveViewVectorEnv`` with ``--envs`` episodes at once (one
batched model call per step), for each reward (``loss``, the thesis's, needs
every stream's loss; ``success``, the enumerate stream's alone), with scenes
read and decoded from their shards at every reset (as in training), then with
every scene decoded once up front and kept in memory (``cache_scenes=True``,
``index.preload()``, outside the timing). A step of the vector environment
counts ``--envs`` environment steps; episode resets are inside the timing.
Then ``ActiveViewContinuous-v0`` on the free rig with a model that takes odometry (``--free-model``, default
``cpu-small-free``: every frame rendered on the fly, the motion of each move passed to the model, scan matching
included), for each reward. With ``--lattice-data`` (a lattice part), ``Seek-v0`` and ``Census-v0`` too, single
and vector, with ``--seek-model`` (default ``cpu-small-seek``), random moves, resets inside the timing, and the
model work per frame in GFLOP beside ``ActiveView-v0``'s model (``--seek-only``: those rows alone, written to
``env-seek.json``). Writes
``benchmarks/results/env.json`` and prints one summary line.

    .venv/bin/python benchmarks/env.py --data data/cpu-small/occluded/val      # about two minutes
    activescene generate --out data/bench --split cluttered --part val --scenes 60 --resolution 64
    .venv/bin/python benchmarks/env.py --seek-only --lattice-data data/bench/cluttered/val
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

import activescene
from activescene.active.env import ActiveViewContinuousEnv, ActiveViewEnv
from activescene.active.env_vector import ActiveViewVectorEnv
from activescene.models.io import load
from common import write_result


def single_rate(env, steps: int, seed: int) -> float:
    """Steps per second of one discrete-move environment (``ActiveView-v0``, ``Seek-v0``) with random moves, resets
    inside the timing."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, _, truncated, _ = env.step(int(rng.integers(7)))
        if truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def continuous_rate(env: ActiveViewContinuousEnv, steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, _, truncated, _ = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
        if truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def vector_rate(env: ActiveViewVectorEnv, steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(rng.integers(7, size=env.num_envs))
    return steps * env.num_envs / (time.perf_counter() - start)


def frame_gflop(model, answer: bool) -> float:
    """The model's work per frame in GFLOP (PyTorch's FLOP counter over a batch of 16 frames): the encoder's
    step, the map read-out and the enumerate stream, and with ``answer`` the class -> position stream (a seek
    query's answer)."""
    from torch.utils.flop_counter import FlopCounterMode

    net, batch = model.network, 16
    enc = net.encoder
    frames = torch.rand(batch, 4, model.config.resolution, model.config.resolution)
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        state = enc.init_state(batch)
        emb, _ = enc.step(frames, state, lambda e: e) if model.config.scene_map.odometry else enc.step(frames, state)
        view = net.read(emb[:, None])
        net.streams["enumerate"](view, {})
        if answer:
            query = {
                "shape": torch.zeros(batch, 1, dtype=torch.long),
                "color": torch.zeros(batch, 1, dtype=torch.long),
                "valid": torch.ones(batch, 1, dtype=torch.bool),
            }
            net.streams["class_to_position"](view, query)
    return counter.get_total_flops() / batch / 1e9


def lattice_rates(args) -> dict:
    """``Seek-v0`` and ``Census-v0``: one environment against the vector version (``--envs`` episodes, one
    batched model call per step), scenes read at each reset (each decodes its 128 views and their JSON) or all
    decoded up front; and the model work per frame beside ``ActiveView-v0``'s."""
    from activescene.active.census_env import CensusEnv, CensusVectorEnv
    from activescene.active.seek_env import SeekEnv
    from activescene.active.seek_env_vector import SeekVectorEnv
    from activescene.query import load_model

    model, rows = load_model(args.seek_model), []
    for name, single_env, vector_env in (
        ("Seek-v0", SeekEnv, SeekVectorEnv),
        ("Census-v0", CensusEnv, CensusVectorEnv),
    ):
        for scenes in ("read", "cached"):
            cache = scenes == "cached"
            single = single_env(args.lattice_data, model, cache_scenes=cache)
            vector = vector_env(args.lattice_data, model, num_envs=args.envs, cache_scenes=cache)
            if cache:
                single.index.preload()
                vector.index.preload()
            single_rate(single, 20, 1)  # warm-up: first reads
            vector_rate(vector, 5, 1)
            s = single_rate(single, args.steps, 0)
            v = vector_rate(vector, max(1, args.steps * 2 // args.envs), 0)
            single.close()
            vector.close()
            rows.append(
                {"env": name, "scenes": scenes, "single_steps_per_s": s, "vector_steps_per_s": v, "ratio": v / s}
            )
    active = load_model(args.model)
    return {
        "model": args.seek_model,
        "data": str(args.lattice_data),
        "rows": rows,
        "gflop_per_frame": {
            f"{args.seek_model} (seek answer)": frame_gflop(model, True),
            f"{args.model} (ActiveView-v0, success)": frame_gflop(active, False),
        },
    }


def lattice_summary(lattice: dict, envs: int) -> str:
    rates = ", ".join(
        f"{r['env']} {r['scenes']}: {r['vector_steps_per_s']:.0f} steps/s with {envs} at once ({r['ratio']:.1f}x one)"
        for r in lattice["rows"]
    )
    work = ", ".join(f"{name} {g:.3f}" for name, g in lattice["gflop_per_frame"].items())
    return f"{rates}; GFLOP per frame: {work}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("data/cpu-small/occluded/val"))
    parser.add_argument("--model", default="cpu-small-active", help="a bundled model or a run folder")
    parser.add_argument("--free-model", default="cpu-small-free", help="a model with odometry for the free rig")
    parser.add_argument("--envs", type=int, default=16, help="episodes of the vector environment (default 16)")
    parser.add_argument("--steps", type=int, default=300, help="steps of the single environment (default 300)")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--lattice-data", type=Path, help="a lattice part: measure Seek-v0 and Census-v0 on it too")
    parser.add_argument("--seek-model", default="cpu-small-seek", help="the model Seek-v0 and Census-v0 watch with")
    parser.add_argument("--seek-only", action="store_true", help="only the lattice rows (needs --lattice-data)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "env.json")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.seek_only and args.lattice_data is None:
        parser.error("--seek-only needs --lattice-data")
    lattice = None if args.lattice_data is None else lattice_rates(args)
    if args.seek_only:
        result = {
            "benchmark": "env",
            "version": activescene.__version__,
            "steps": args.steps,
            "envs": args.envs,
            "lattice": lattice,
            "machine": {
                "cpus": os.cpu_count(),
                "torch_threads": torch.get_num_threads(),
                "platform": platform.platform(),
            },
        }
        write_result(args.out.with_name("env-seek.json"), result, lattice_summary(lattice, args.envs))
        return 0
    model = load(args.model).model
    rows = []
    for scenes in ("read", "cached"):
        for reward in ("loss", "success"):
            cache = scenes == "cached"
            single = ActiveViewEnv(args.data, model, reward=reward, cache_scenes=cache)
            vector = ActiveViewVectorEnv(args.data, model, num_envs=args.envs, reward=reward, cache_scenes=cache)
            if cache:  # every scene decoded once, before the timing
                single.index.preload()
                vector.index.preload()
            single_rate(single, 20, 1)  # warm-up: first reads, allocator
            vector_rate(vector, 5, 1)
            s = single_rate(single, args.steps, 0)
            v = vector_rate(vector, max(1, args.steps * 2 // args.envs), 0)
            vector.close()
            rows.append(
                {"reward": reward, "scenes": scenes, "single_steps_per_s": s, "vector_steps_per_s": v, "ratio": v / s}
            )
    free_model, continuous = load(args.free_model).model, []
    for reward in ("loss", "success"):
        env = ActiveViewContinuousEnv(args.data, free_model, rig="free", reward=reward)
        continuous_rate(env, 10, 1)  # warm-up: the renderer's context, first reads
        continuous.append({"reward": reward, "steps_per_s": continuous_rate(env, max(1, args.steps // 4), 0)})
        env.close()
    result = {
        "benchmark": "env",
        "version": activescene.__version__,
        "model": args.model,
        "data": str(args.data),
        "envs": args.envs,
        "steps": args.steps,
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(), "platform": platform.platform()},
        "rows": rows,
        "free_model": args.free_model,
        "continuous_free": continuous,
        "lattice": lattice,
    }
    summary = "; ".join(
        f"reward {r['reward']}, scenes {r['scenes']}: single {r['single_steps_per_s']:.0f} "
        f"steps/s, {args.envs} at once {r['vector_steps_per_s']:.0f} steps/s ({r['ratio']:.1f}x)"
        for r in rows
    )
    rates = ", ".join(f"reward {c['reward']} {c['steps_per_s']:.0f} steps/s" for c in continuous)
    summary += f"; continuous free rig with odometry ({args.free_model}): {rates}"
    if lattice is not None:
        summary += "; " + lattice_summary(lattice, args.envs)
    write_result(args.out, result, summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
