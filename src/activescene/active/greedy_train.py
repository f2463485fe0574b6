"""Training ``greedy`` (the module docstring of ``active.greedy``): DAgger rounds on a train part, each round's
scorer scored on a val part by the scene model's own answers, the best kept, resumed from the last finished
round."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from activescene.active.greedy import FEATURES, POLICY_NAME, QUALITY_PIXELS, Scorer, file_stem, run_episode
from activescene.active.greedy_config import GreedyConfig
from activescene.active.greedy_store import model_digest, save_scorer
from activescene.active.lattice import check_one_part, load_scenes, task_episodes
from activescene.active.tasks import Recognition, SeekEpisode
from activescene.errors import CheckpointError, ConfigError
from activescene.scene.lattice import LATTICE_MOVES, lattice_camera, move_distances, move_table


def check_parts(model, data: Path | str, val: Path | str) -> None:
    """Both parts exist, are parts, differ, and suit the model (images, field of view, a free pose head)."""
    for part, flag in ((data, "--data"), (val, "--val")):
        check_one_part(part, flag)
        model.config.input_spec().check_part(part)
    if Path(data).resolve() == Path(val).resolve():
        raise ConfigError(
            f"--val {val}: the same part as --data; the rounds are chosen on held-out scenes (a val part)"
        )


# -- training -------------------------------------------------------------------------------------------------------
def fit(scorer: Scorer, x: np.ndarray, y: np.ndarray, epochs: int, lr: float, seed: int) -> float:
    """Full-batch Adam on MSE; returns the last loss."""
    torch.manual_seed(seed)
    opt = torch.optim.Adam(scorer.parameters(), lr=lr)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)
    loss = torch.tensor(0.0)
    for _ in range(epochs):
        opt.zero_grad()
        loss = nn.functional.mse_loss(scorer(xt), yt)
        loss.backward()
        opt.step()
    return float(loss.detach())


def _scene_of(episode) -> int:
    return episode.scene if isinstance(episode, SeekEpisode) else episode[0]


def score_on(model, scorer, scenes, rays, table, distances, episodes, frames, recognition, seed) -> np.ndarray:
    """(episodes,) the model's success (seek) or recall (census) after the last frame along the scorer's
    paths."""
    out = []
    for i, e in enumerate(episodes):
        w, _ = run_episode(
            model, scorer, scenes[_scene_of(e)], rays, table, distances, e, frames, recognition, [seed, i, 17]
        )
        out.append(w.success[-1])
    return np.asarray(out)


def _check_setup(path: Path, setup: dict[str, Any]) -> None:
    """A resumed run must be the same run: its settings (but the number of rounds), parts, recognition rule and
    scene-model weights as recorded by its first start; the record is written on the first start."""
    if path.exists():
        try:
            before = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CheckpointError(f"{path}: unreadable ({exc}); delete {path.parent} to start over") from exc
        for key in ("config", "data", "val", "recognition", "model_sha256"):
            was, now = before.get(key), setup[key]
            if key == "config" and isinstance(was, dict):
                diff = [k for k in now if was.get(k) != now[k]]
                if diff:
                    given = ", ".join(f"{k} {was.get(k)!r}" for k in diff)
                    raise ConfigError(
                        f"{path.parent}: started with other settings ({given}); rerun with those, or "
                        "choose another --out"
                    )
            elif was != now:
                what = "scene-model weights" if key == "model_sha256" else key
                raise ConfigError(
                    f"{path.parent}: started with other {what} ({was!r}); rerun with those, or choose another --out"
                )
        return
    path.write_text(json.dumps(setup, indent=1) + "\n")


def train_greedy(
    model,
    data: Path | str,
    val: Path | str,
    out: Path | str,
    config: GreedyConfig | None = None,
    recognition: Recognition | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """DAgger rounds on the train part ``data`` (``GreedyConfig``), each round's scorer scored on the val part
    ``val`` by ``model``'s own answers; the best round's scorer saved into ``out``. Resumes from
    ``out/greedy-TASK/`` (each finished round's data, scorer and val score)."""
    from safetensors.torch import load_file, save_file
    from torch.utils.tensorboard import SummaryWriter

    config = config or GreedyConfig()
    recognition = recognition or Recognition()
    task, width = config.task, len(FEATURES[config.task])
    check_parts(model, data, val)
    out = Path(out)
    work = out / file_stem(task)
    work.mkdir(parents=True, exist_ok=True)
    source = getattr(model, "source", None)
    setup = {
        "config": {k: v for k, v in asdict(config).items() if k != "rounds"},
        "data": str(Path(data).resolve()),
        "val": str(Path(val).resolve()),
        "recognition": asdict(recognition),
        "model_sha256": model_digest(source) if source else None,
    }
    _check_setup(work / "setup.json", setup)
    t0 = time.time()
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if progress else (lambda s: None)
    say(f"greedy {task}: reading up to {config.scenes} train and {config.val_episodes} val scenes")
    train_scenes, rays = load_scenes(data, config.scenes, recognition, keep_frames=True)
    val_scenes, _ = load_scenes(val, config.val_episodes, recognition, keep_frames=True)
    say(f"greedy {task}: {len(train_scenes)} train and {len(val_scenes)} val scenes read")
    table = move_table(lattice_camera(train_scenes[0].meta))
    distances = move_distances(table)
    val_eps, _ = task_episodes(task, [s.meta for s in val_scenes], config.val_episodes, config.seed)
    writer = SummaryWriter(str(work / "tb"))
    xs, ys, history = [], [], []
    scorer: Scorer | None = None
    for r in range(config.rounds):
        done = work / f"round-{r}.npz"
        if done.exists():  # a finished round: its data and val score, then its scorer
            try:
                saved = np.load(done)
                xs.append(saved["x"])
                ys.append(saved["y"])
                history.append(json.loads((work / f"round-{r}.json").read_text()))
                scorer = Scorer(width, config.hidden)
                scorer.load_state_dict(load_file(str(work / f"round-{r}.safetensors")))
            except Exception as exc:  # numpy's, json's and safetensors' errors alike: name the files
                why = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
                raise CheckpointError(
                    f"{work}: round {r}'s files are damaged ({why}); delete {done.name} and the "
                    "later rounds' files to redo them"
                ) from exc
            scorer.eval()
            say(f"  round {r}: done before (val {history[-1]['val_success']:.3f})")
            continue
        rng = np.random.default_rng([config.seed, r, 23])
        eps, _ = task_episodes(task, [s.meta for s in train_scenes], config.episodes, config.seed * 1000 + r)
        gathered_x, gathered_y = [], []
        start = time.time()
        for i, e in enumerate(eps):
            _, data_i = run_episode(
                model,
                scorer,
                train_scenes[_scene_of(e)],
                rays,
                table,
                distances,
                e,
                config.frames,
                recognition,
                [config.seed, r, i, 29],
                rng,
                collect=True,
            )
            for f, u in data_i:
                gathered_x.append(f)
                gathered_y.append(u)
            if progress and (i + 1) % 200 == 0:
                rate = (time.time() - start) / (i + 1)
                say(
                    f"  round {r}: {i + 1}/{len(eps)} episodes, {len(gathered_x)} states, "
                    f"ETA {rate * (len(eps) - i - 1) / 60:.1f} min for this round"
                )
        x = np.stack(gathered_x) if gathered_x else np.zeros((0, len(LATTICE_MOVES), width), np.float32)
        y = np.stack(gathered_y) if gathered_y else np.zeros((0, len(LATTICE_MOVES)), np.float32)
        xs.append(x)
        ys.append(y)
        scorer = Scorer(width, config.hidden, seed=config.seed + r)
        loss = fit(scorer, np.concatenate(xs), np.concatenate(ys), config.epochs, config.lr, config.seed + r)
        scorer.eval()
        val_success = float(
            score_on(
                model, scorer, val_scenes, rays, table, distances, val_eps, config.frames, recognition, config.seed
            ).mean()
        )
        entry = {
            "round": r,
            "states": int(sum(len(a) for a in xs)),
            "loss": loss,
            "val_success": val_success,
            "minutes": (time.time() - t0) / 60,
        }
        history.append(entry)
        save_file(scorer.state_dict(), str(work / f"round-{r}.safetensors"))
        (work / f"round-{r}.json").write_text(json.dumps(entry) + "\n")
        np.savez(work / f"round-{r}.tmp.npz", x=x, y=y)
        (work / f"round-{r}.tmp.npz").replace(done)  # last: a round is done once its data are
        writer.add_scalar(f"greedy-{task}/loss", loss, r)
        writer.add_scalar(f"greedy-{task}/val", val_success, r)
        say(
            f"  round {r}: {entry['states']} states, loss {loss:.4f}, val {'success' if task == 'seek' else 'recall'}"
            f" after {config.frames} frames {val_success:.3f} ({entry['minutes']:.1f} min)"
        )
    writer.close()
    best = max(history, key=lambda h: h["val_success"])
    scorer = Scorer(width, config.hidden)
    scorer.load_state_dict(load_file(str(work / f"round-{best['round']}.safetensors")))
    record = {
        "policy": POLICY_NAME,
        "task": task,
        "model": str(source),
        "model_sha256": setup["model_sha256"],
        "data": str(data),
        "val": str(val),
        "config": asdict(config),
        "recognition": asdict(recognition),
        "quality_pixels": QUALITY_PIXELS,
        "rounds": history,
        "chosen_round": best["round"],
    }
    save_scorer(scorer, out, record)
    return record
