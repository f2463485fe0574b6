"""Active vs. passive vision (thesis figure 4.1): enumeration success after each frame, per policy.

Every policy watches the same episodes (``active_episodes``): the first
``episodes`` scenes of a part (cycled if there are fewer), each from a start
view drawn from (seed, episode). After each of the ``frames`` frames the
enumerate stream lists the objects it believes are there and is scored as in
docs/evaluation.md. The views of a batch of scenes are observed once and
shared by every policy (``activescene.active.rollout.Observations``).

The result holds, per policy, the mean success after each frame with a 95%
bootstrap band, the paired difference to a ``reference`` policy (the learned
one, by default) after each frame with its paired 95% interval, how many
different views the policy saw and which moves it took, and the views and
success of every episode. ``evaluate.active_report.write_active_report`` turns it into a PNG of the
curves, a CSV, a Markdown summary, ``active.json`` and ``episodes.png``: a few
episodes from above, the views each policy took numbered in order.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from activescene.active.episodes import RANDOM_MOVES_STREAM, active_episodes, episode_batches
from activescene.active.policies import OpenLoop, Policy, make_policy
from activescene.active.rollout import Observations, rollout
from activescene.data.clips import ACTIONS
from activescene.data.read import evaluation_parts
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.evaluate.metrics import bootstrap_interval, paired_difference
from activescene.models.io import PLAN_FILE, load, model_folder
from activescene.models.model import SceneModel
from activescene.protocol import EPISODE_FRAMES, MAX_EPISODES, MAX_FRAMES

DEFAULT_POLICIES = (
    "greedy",
    "open-loop",
    "nbv-entropy",
    "nbv-coverage",
    "static+5",
    "static+2",
    "static+1",
    "random",
    "oracle",
)
"""``greedy`` needs a Q stream and ``open-loop`` a searched plan beside the model (``plan.json``,
``activescene search-plan``); both are left out, with a note, where the model has none."""


def load_plan(run: Path | str) -> OpenLoop | None:
    """The open-loop plan stored beside a model (``plan.json``), or None."""
    path = model_folder(run) / PLAN_FILE
    if not path.exists():
        path = Path(run) / PLAN_FILE
    if not path.exists():
        return None
    try:
        moves = json.loads(path.read_text())["moves"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: unreadable plan ({exc})") from exc
    return OpenLoop(moves, name="open-loop")


def resolve_policies(
    run: Path | str, model: SceneModel, names: tuple[str, ...], explicit: bool, notes: list[str] | None = None
) -> list[Policy]:
    """Policies by name; ``open-loop`` is the plan stored with the model. Where the model lacks what a policy
    needs (a Q stream, a plan, a map), an explicit request is an error and a default one is dropped with a note
    (printed, or appended to ``notes`` for the caller to print once its own checks have passed)."""
    collect = notes
    policies, notes = [], ([] if notes is None else notes)
    for name in names:
        if name == "greedy" and model.q_values is None:
            notes.append(f"{run}: no Q stream, so no greedy policy (train one: docs/active.md)")
        elif name == "open-loop" and load_plan(run) is None:
            notes.append(f"{run}: no {PLAN_FILE}, so no open-loop plan (`activescene search-plan`)")
        elif name == "open-loop":
            policies.append(load_plan(run))
            continue
        elif name.startswith("nbv") and model.encoder.embedding_kind != "map":
            notes.append(f"{run}: {name} reads a scene_map model's map; {model.config.encoder} has none")
        else:
            policies.append(make_policy(name))
            continue
        if explicit:
            raise ConfigError(notes[-1])
    if collect is None:
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
    if not policies:
        raise ConfigError("no policy left to evaluate")
    return policies


def run_episodes(
    model: SceneModel,
    data: Path | str,
    policies: list[Policy],
    episodes: int,
    frames: int,
    seed: int = 0,
    batch_size: int = 50,
    device: str = "cpu",
    num_workers: int = 0,
    progress: bool = False,
) -> dict[str, dict[str, np.ndarray]]:
    """Every policy on the same episodes: per policy ``success`` (episodes, frames), ``views`` (episodes, frames)
    and ``actions`` (episodes, frames - 1)."""
    if not 1 <= frames <= MAX_FRAMES:
        raise ConfigError(f"--frames: expected 1 to {MAX_FRAMES}, got {frames}")
    if not 1 <= episodes <= MAX_EPISODES:
        raise ConfigError(f"--episodes: expected 1 to {MAX_EPISODES}, got {episodes}")
    device = resolve_device(device)
    rngs = {p.name: np.random.default_rng([seed, RANDOM_MOVES_STREAM]) for p in policies}  # the same for every model
    out: dict[str, dict[str, list]] = {p.name: {"success": [], "views": [], "actions": []} for p in policies}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes * len(policies), desc="evaluate-active", unit="episode", file=sys.stderr)
    for batch, start in episode_batches(model, data, episodes, seed, batch_size, device, num_workers):
        observations = Observations(model, batch["frames"])
        for policy in policies:
            result = rollout(
                model, batch, start, frames, policy, rngs[policy.name], score=True, observations=observations
            )
            for key, value in (("success", result.success), ("views", result.views), ("actions", result.actions)):
                out[policy.name][key].append(value.cpu().numpy())
            if bar is not None:
                bar.update(len(start))
    if bar is not None:
        bar.close()
    return {name: {k: np.concatenate(v) for k, v in d.items()} for name, d in out.items()}


def run_agent(
    act,
    data: Path | str,
    model: SceneModel | str | Path,
    episodes: int = 500,
    frames: int = EPISODE_FRAMES,
    seed: int = 0,
    num_envs: int = 50,
    observation: str = "frame",
    device: str = "cpu",
) -> np.ndarray:
    """Any agent on the episodes every policy watches (``active_episodes``), through the vector environment:
    ``act(observations, infos)`` returns the moves (num_envs,) for a batch of observations in the
    ``observation`` convention (``activescene.active.env``), e.g. a Stable-Baselines3 model's
    ``predict(obs, deterministic=True)[0]``. Returns the success after each frame, (episodes, frames)."""
    from activescene.active.env_vector import ActiveViewVectorEnv

    if not 1 <= frames <= MAX_FRAMES:
        raise ConfigError(f"frames: expected 1 to {MAX_FRAMES}, got {frames}")
    n = min(num_envs, episodes)
    env = ActiveViewVectorEnv(
        data, model, num_envs=n, frames=frames, observation=observation, reward="success", device=device
    )
    plan = active_episodes(len(env.index), env.num_views, episodes, seed)
    rows = []
    for i in range(0, episodes, n):
        chunk = plan[i : i + n]
        chunk = chunk + [chunk[-1]] * (n - len(chunk))  # the last batch padded, the padding dropped below
        obs, info = env.reset(
            seed=seed + i, options={"scene": [e["scene"] for e in chunk], "start": [e["start"] for e in chunk]}
        )
        success = [info["success_rate"]]
        for _ in range(frames - 1):
            obs, _, _, _, info = env.step(np.asarray(act(obs, info)).reshape(-1))
            success.append(info["success_rate"])
        rows.append(np.stack(success, 1)[: min(n, episodes - i)])
    return np.concatenate(rows)


@torch.no_grad()
def evaluate_active(
    run: Path | str,
    data: Path | str,
    episodes: int = 500,
    frames: int = EPISODE_FRAMES,
    policies: tuple[str, ...] = DEFAULT_POLICIES,
    seed: int = 0,
    batch_size: int = 50,
    resamples: int = 1000,
    device: str = "cpu",
    num_workers: int = 0,
    allow_incomplete: bool = False,
    reference: str | None = "greedy",
    explicit: bool = False,
    progress: bool = False,
    model: SceneModel | None = None,
    require_reference: bool = False,
) -> dict[str, Any]:
    """Score ``policies`` on ``episodes`` episodes of ``data`` (one part). ``explicit``: the policies were asked
    for by name, so one the model cannot run is an error (default ones are dropped with a note); so is a
    ``reference`` not among them with ``require_reference`` (else no paired column)."""
    device = resolve_device(device)  # malformed or absent: refused before anything is read
    parts = evaluation_parts(data, allow_incomplete=allow_incomplete)
    if not (Path(data) / "manifest.json").exists():
        raise ConfigError(f"--data {data}: name one part (e.g. {next(iter(parts.values()))}), not a dataset root")
    model = model if model is not None else load(run, device).model
    if not 1 <= frames <= MAX_FRAMES:
        raise ConfigError(f"--frames: expected 1 to {MAX_FRAMES}, got {frames}")
    if not 1 <= episodes <= MAX_EPISODES:
        raise ConfigError(f"--episodes: expected 1 to {MAX_EPISODES}, got {episodes}")
    notes: list[str] = []
    chosen = resolve_policies(run, model, policies, explicit, notes)
    names = [p.name for p in chosen]
    if require_reference and reference not in names:
        raise ConfigError(f"--reference {reference!r}: not one of the policies evaluated ({', '.join(names)})")
    for note in notes:  # the checks passed: what was dropped, said once
        print(f"note: {note}", file=sys.stderr)
    reference = reference if reference in names else None
    runs = run_episodes(model, data, chosen, episodes, frames, seed, batch_size, device, num_workers, progress)
    summary = {}
    for policy in chosen:
        name = policy.name
        success, views, actions = runs[name]["success"], runs[name]["views"], runs[name]["actions"]
        ones = np.ones(len(success))
        bands = [bootstrap_interval(success[:, f], ones, resamples, seed) for f in range(frames)]
        mean = success.mean(0)
        taken = np.bincount(actions.ravel(), minlength=len(ACTIONS))
        entry = {
            "mean": mean.tolist(),
            "low": [b[0] for b in bands],
            "high": [b[1] for b in bands],
            "peak": float(mean.max()),
            "frames_to_peak": int(mean.argmax()) + 1,
            "at_5": float(mean[min(4, frames - 1)]),
            "at_14": float(mean[min(13, frames - 1)]),
            "distinct_views": float(np.mean([len(set(row)) for row in views.tolist()])),
            "moves": dict(zip((f"{a:+d}" for a in ACTIONS), (taken / max(1, taken.sum())).tolist(), strict=True)),
            "uses_truth": policy.uses_truth,
            "episodes_success": success.round(3).tolist(),
            "episodes_views": views.tolist(),
        }
        if isinstance(policy, OpenLoop):
            entry["plan"] = list(policy.moves)
        if reference is not None and name != reference:
            ref = runs[reference]["success"]
            diffs = [
                paired_difference((ref[:, f], ones), (success[:, f], ones), resamples, seed) for f in range(frames)
            ]
            entry["reference_minus"] = {k: [d[k] for d in diffs] for k in ("value", "low", "high")}
        summary[name] = entry
    return {
        "run": str(run),
        "data": str(data),
        "episodes": episodes,
        "frames": frames,
        "seed": seed,
        "reference": reference,
        "policies": summary,
    }
