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
success of every episode. ``write_active_report`` turns it into a PNG of the
curves, a CSV, a Markdown summary, ``active.json`` and ``episodes.png``: a few
episodes from above, the views each policy took numbered in order.
"""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from activescene.active.episodes import MAX_FRAMES, RANDOM_MOVES_STREAM, active_episodes, episode_batches
from activescene.active.policies import OpenLoop, Policy, make_policy
from activescene.active.rollout import Observations, rollout
from activescene.data.clips import ACTIONS
from activescene.data.read import evaluation_parts
from activescene.data.shards import atomic_write_bytes, atomic_write_text
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.evaluate.metrics import bootstrap_interval, paired_difference
from activescene.models.io import PLAN_FILE, load, model_folder
from activescene.models.model import SceneModel
from activescene.protocol import EPISODE_FRAMES, MAX_EPISODES

DEFAULT_POLICIES = ("greedy", "open-loop", "nbv-entropy", "nbv-coverage", "static+5", "static+2", "static+1", "random",
                    "oracle")  # fmt: skip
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
    model: SceneModel, data: Path | str, policies: list[Policy], episodes: int, frames: int, seed: int = 0,
    batch_size: int = 50, device: str = "cpu", num_workers: int = 0, progress: bool = False,
) -> dict[str, dict[str, np.ndarray]]:  # fmt: skip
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
            result = rollout(model, batch, start, frames, policy, rngs[policy.name], score=True,
                             observations=observations)  # fmt: skip
            for key, value in (("success", result.success), ("views", result.views), ("actions", result.actions)):
                out[policy.name][key].append(value.cpu().numpy())
            if bar is not None:
                bar.update(len(start))
    if bar is not None:
        bar.close()
    return {name: {k: np.concatenate(v) for k, v in d.items()} for name, d in out.items()}


def run_agent(
    act, data: Path | str, model: SceneModel | str | Path, episodes: int = 500, frames: int = EPISODE_FRAMES,
    seed: int = 0, num_envs: int = 50, observation: str = "frame", device: str = "cpu",
) -> np.ndarray:  # fmt: skip
    """Any agent on the episodes every policy watches (``active_episodes``), through the vector environment:
    ``act(observations, infos)`` returns the moves (num_envs,) for a batch of observations in the
    ``observation`` convention (``activescene.active.env``), e.g. a Stable-Baselines3 model's
    ``predict(obs, deterministic=True)[0]``. Returns the success after each frame, (episodes, frames)."""
    from activescene.active.env_vector import ActiveViewVectorEnv

    if not 1 <= frames <= MAX_FRAMES:
        raise ConfigError(f"frames: expected 1 to {MAX_FRAMES}, got {frames}")
    n = min(num_envs, episodes)
    env = ActiveViewVectorEnv(data, model, num_envs=n, frames=frames, observation=observation, reward="success",
                              device=device)  # fmt: skip
    plan = active_episodes(len(env.index), env.num_views, episodes, seed)
    rows = []
    for i in range(0, episodes, n):
        chunk = plan[i : i + n]
        chunk = chunk + [chunk[-1]] * (n - len(chunk))  # the last batch padded, the padding dropped below
        obs, info = env.reset(seed=seed + i, options={"scene": [e["scene"] for e in chunk],
                                                      "start": [e["start"] for e in chunk]})  # fmt: skip
        success = [info["success_rate"]]
        for _ in range(frames - 1):
            obs, _, _, _, info = env.step(np.asarray(act(obs, info)).reshape(-1))
            success.append(info["success_rate"])
        rows.append(np.stack(success, 1)[: min(n, episodes - i)])
    return np.concatenate(rows)


@torch.no_grad()
def evaluate_active(
    run: Path | str, data: Path | str, episodes: int = 500, frames: int = EPISODE_FRAMES,
    policies: tuple[str, ...] = DEFAULT_POLICIES, seed: int = 0, batch_size: int = 50, resamples: int = 1000,
    device: str = "cpu", num_workers: int = 0, allow_incomplete: bool = False, reference: str | None = "greedy",
    explicit: bool = False, progress: bool = False, model: SceneModel | None = None, require_reference: bool = False,
) -> dict[str, Any]:  # fmt: skip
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
            diffs = [paired_difference((ref[:, f], ones), (success[:, f], ones), resamples, seed)
                     for f in range(frames)]  # fmt: skip
            entry["reference_minus"] = {k: [d[k] for d in diffs] for k in ("value", "low", "high")}
        summary[name] = entry
    return {"run": str(run), "data": str(data), "episodes": episodes, "frames": frames, "seed": seed,
            "reference": reference, "policies": summary}  # fmt: skip


EPISODE_KEYS = ("episodes_success", "episodes_views", "episodes_spl", "episodes_moves")
"""Per-episode arrays of a policy's result: written apart (``episodes.json``, compact), read back by
``load_active_result``."""


def split_episodes(result: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The result without its per-episode arrays, and those arrays by policy."""
    summary = {**result, "policies": {n: {k: v for k, v in s.items() if k not in EPISODE_KEYS}
                                      for n, s in result["policies"].items()}}  # fmt: skip
    episodes = {n: {k: s[k] for k in EPISODE_KEYS if k in s} for n, s in result["policies"].items()}
    return summary, episodes


def load_active_result(folder: Path | str) -> dict[str, Any]:
    """A result written by ``write_active_report``, per-episode arrays included (to redraw or compare it)."""
    folder = Path(folder)
    result = json.loads((folder / "active.json").read_text())
    episodes_path = folder / "episodes.json"
    if episodes_path.exists():
        for name, arrays in json.loads(episodes_path.read_text()).items():
            result["policies"][name].update(arrays)
    return result


def commonest(moves: dict[str, float], top: int = 2) -> str:
    """The ``top`` most frequent moves and their shares, e.g. ``+5 (81%), -5 (12%)``."""
    ranked = sorted(moves.items(), key=lambda kv: -kv[1])[:top]
    return ", ".join(f"{move} ({share:.0%})" for move, share in ranked if share > 0) or "-"


def _cell(s: dict[str, Any], f: int) -> str:
    return f"{s['mean'][f]:.3f} [{s['low'][f]:.3f}, {s['high'][f]:.3f}]"


def report_table(result: dict[str, Any], at: tuple[int, ...] = (2, 5, 8, 14)) -> list[str]:
    """Markdown rows: each policy's success at the frames ``at`` (1-based), its paired difference to the
    reference at frame 5, different views seen, commonest moves."""
    frames = result["frames"]
    at = tuple(f for f in at if f <= frames) or (frames,)
    ref = result.get("reference")
    f5 = min(5, frames)
    head = "| policy | " + " | ".join(f"frame {f}" for f in at) + " |"
    sep = "|---|" + "---|" * len(at)
    if ref:
        head += f" {ref} minus it, frame {f5} |"
        sep += "---|"
    lines = [head + " different views seen | commonest moves |", sep + "---|---|"]
    for name, s in result["policies"].items():
        label = f"{name} (uses the truth)" if s.get("uses_truth") else name
        row = f"| {label} | " + " | ".join(_cell(s, f - 1) for f in at) + " |"
        if ref:
            d = s.get("reference_minus")
            k = f5 - 1
            row += f" {d['value'][k]:+.3f} [{d['low'][k]:+.3f}, {d['high'][k]:+.3f}] |" if d else " - |"
        row += f" {s['distinct_views']:.1f} | {commonest(s['moves'])} |"
        lines.append(row)
    return lines


REPORT_FILES = ("active.json", "active.csv", "active.png", "active.md", "episodes.json", "episodes.png", "paths.png")
"""The files ``write_active_report`` (and a lattice report, ``paths.png``) writes into its folder."""


def write_active_report(result: dict[str, Any], out: Path | str, pictures: int = 3,
                        table_lines: list[str] | None = None) -> dict[str, Path]:  # fmt: skip
    """``active.json`` (and ``episodes.json``), ``.csv``, ``.png`` (the curves) and ``.md`` of a result;
    ``table_lines``: the Markdown lines (default the ring's table), and then no episode pictures."""
    from activescene.locks import make_folder, refuse_folders
    from activescene.plots import curves_png

    out = make_folder(out, what="--out")
    paths = {"json": out / "active.json", "csv": out / "active.csv", "png": out / "active.png", "md": out / "active.md",
             "episodes_json": out / "episodes.json"}  # fmt: skip
    refuse_folders(out / name for name in REPORT_FILES)  # before any file is rewritten
    summary, episodes = split_episodes(result)
    atomic_write_text(paths["json"], json.dumps(summary, indent=1) + "\n")
    atomic_write_text(paths["episodes_json"], json.dumps(episodes, separators=(",", ":")) + "\n")
    with io.StringIO(newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["policy", "frame", "mean", "low", "high"])
        for name, s in result["policies"].items():
            for i, (m, lo, hi) in enumerate(zip(s["mean"], s["low"], s["high"], strict=True)):
                writer.writerow([name, i + 1, f"{m:.4f}", f"{lo:.4f}", f"{hi:.4f}"])
        atomic_write_text(paths["csv"], f.getvalue())
    lattice = result.get("rig") == "lattice"  # seek or census on a lattice part (activescene.evaluate.lattice)
    ylabel = {"seek": "seek success", "census": "census recall"}[result["task"]] if lattice else "enumeration success"
    title = f"{result['task'] if lattice else 'where to look next'}: {result['episodes']} episodes (95% bands)"
    png = curves_png(result["policies"], result["frames"], ylabel, title, result.get("reference"))
    atomic_write_bytes(paths["png"], png)
    if table_lines is not None:  # a report of its own (seek and census on a lattice part)
        atomic_write_text(paths["md"], "\n".join(table_lines) + "\n")
        return paths
    lines = [
        f"Enumeration success rate after each frame, {result['episodes']} episodes of {result['frames']} frames on",
        f"`{result['data']}` (the same scenes and start views for every policy; 95% bootstrap intervals"
        + (
            f"; the difference to {result['reference']} with a paired 95% interval)."
            if result.get("reference")
            else ")."
        ),
        "Thesis (figure 4.1): greedy peaked at 0.87 after 5 frames; static +2 reached about 0.81 by frame 14.",
        "",
        *report_table(result),
    ]
    plans = [(n, s["plan"]) for n, s in result["policies"].items() if "plan" in s]
    for name, moves in plans:
        lines += ["", f"{name}: the moves " + ", ".join(f"{m:+d}" for m in moves) + " (searched on a val part)."]
    atomic_write_text(paths["md"], "\n".join(lines) + "\n")
    if pictures:
        paths["episodes"] = write_episode_pictures(result, out / "episodes.png", pictures)
    return paths


PICTURED = ("open-loop", "nbv-entropy", "static+5", "oracle")
"""Beside the reference, the policies ``episodes.png`` shows where the result has them (else the first ones)."""


def write_episode_pictures(result: dict[str, Any], out: Path, count: int = 3, columns: int = 5) -> Path:
    """``count`` episodes (rows) for up to ``columns`` policies (the reference and ``PICTURED``): the room from
    above, the views the policy took numbered in order (1 = the start, a star), and its success after frames
    2, 5 and the last."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from activescene.data.index import SceneIndex
    from activescene.data.show import save_figure, top_down

    index = SceneIndex(result["data"])
    names = [n for n in (result.get("reference"), *PICTURED) if n in result["policies"]]
    names += [n for n in result["policies"] if n not in names]
    names = list(dict.fromkeys(names))[:columns]
    count = min(count, result["episodes"])
    frames = result["frames"]
    shown = sorted({min(2, frames), min(5, frames), frames})
    fig, axes = plt.subplots(count, len(names), figsize=(3.2 * len(names), 3.5 * count), squeeze=False)
    for row in range(count):
        meta = index.read(row % len(index)).meta
        where = {v["index"]: np.asarray(v["cam_to_world"])[:2, 3] for v in meta["views"]}
        for col, name in enumerate(names):
            s = result["policies"][name]
            ax = axes[row, col]
            path, success = s["episodes_views"][row], s["episodes_success"][row]
            top_down(ax, meta, faint=True, highlight=None)
            xy = np.array([where[v] for v in path])
            ax.plot(xy[:, 0], xy[:, 1], "-", color="yellow", lw=0.8, alpha=0.6)
            ax.plot(*where[path[0]], "*", color="yellow", ms=12, mec="black")
            order: dict[int, list[int]] = {}
            for k, v in enumerate(path):
                order.setdefault(v, []).append(k + 1)
            for v, ks in order.items():
                x, y = where[v] * 1.17
                ax.annotate(",".join(map(str, ks)), (x, y), color="yellow", fontsize=7, fontweight="bold",
                            ha="center", va="center")  # fmt: skip
            ax.set_xlim(-1.75, 1.75)
            ax.set_ylim(-1.75, 1.75)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            scores = ", ".join(f"f{f} {success[f - 1]:.2f}" for f in shown)
            ax.set_title(f"{name}\nsuccess {scores}", fontsize=8)
            if col == 0:
                ax.set_ylabel(meta["id"], fontsize=8)
    fig.suptitle("views taken in order (1 = the start, a star) and the listing's success after frames "
                 + ", ".join(map(str, shown)), fontsize=10)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, out, dpi=90)
    return out
