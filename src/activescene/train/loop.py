"""The training loop: one code path for the CPU, one GPU and ``torchrun`` (DDP).

``train(config, run)`` builds the model, the step-indexed data stream, the
optimizer and the schedule, and runs ``config.train.updates`` updates: one
backward per batch of clips, the loss summed over streams and steps. Rank 0
writes TensorBoard events (every stream's loss, learning rate, gradient norm,
validation metrics), ``log.jsonl`` (the same numbers, one line per log step),
checkpoints, the merged config and, at the end, ``curves.png``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from activescene.data.clips import ClipDataset, UpdateBatchSampler, collate, evaluation_dataset, evaluation_items
from activescene.data.read import check_part
from activescene.errors import ConfigError
from activescene.evaluate.metrics import ratio
from activescene.evaluate.scoring import score_dataset, to_device
from activescene.locks import folder_lock
from activescene.models.io import FOLDERS, load
from activescene.models.model import SceneModel, build_model
from activescene.train import distributed
from activescene.train.checkpoint import load_training_state, resume_point, save_checkpoint, write_config
from activescene.train.config import RunConfig, TrainConfig
from activescene.train.objective import ActiveObjective, RolloutObjective, SupervisedObjective
from activescene.train.run_folder import (
    clear_leftovers,
    kept_decoding,
    refuse_foreign_folder,
    same_run_again,
    truncate_log,
)


def make_optimizer(model: torch.nn.Module, config: TrainConfig) -> torch.optim.Optimizer:
    if config.optimizer == "rmsprop":
        trained = [p for p in model.parameters() if p.requires_grad]
        return torch.optim.RMSprop(trained, lr=config.lr, weight_decay=config.weight_decay)
    decay = [p for n, p in model.named_parameters() if p.ndim >= 2 and p.requires_grad]
    no_decay = [p for n, p in model.named_parameters() if p.ndim < 2 and p.requires_grad]
    groups = [{"params": decay, "weight_decay": config.weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=config.lr)


def make_scheduler(optimizer: torch.optim.Optimizer, config: TrainConfig) -> torch.optim.lr_scheduler.LambdaLR:
    def factor(step: int) -> float:
        if step < config.warmup_updates:
            return (step + 1) / config.warmup_updates
        if config.schedule == "constant":
            return 1.0
        progress = (step - config.warmup_updates) / max(1, config.updates - config.warmup_updates)
        return 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


@dataclass
class TrainResult:
    metrics: dict[str, Any]
    """The last logged losses and metrics."""
    model: SceneModel
    """The trained model (on this rank)."""
    step: int


def train(
    config: RunConfig,
    run: Path | str,
    resume: bool = False,
    progress: bool = True,
    stop_at: int | None = None,
) -> TrainResult:
    """Train (or resume) into the folder ``run``.

    ``stop_at`` ends the run after that many updates (with a checkpoint) while
    the schedule still follows ``config.train.updates``: a time slice of a long
    run, continued later with ``resume=True``.
    """
    config.validate()
    run = Path(run)
    tc = config.train
    check_step_memory(config)
    ctx = distributed.setup(tc.device)
    if tc.batch_size % ctx.world_size:
        raise ConfigError(f"train.batch_size {tc.batch_size} must be divisible by the {ctx.world_size} ranks")
    if not resume:
        refuse_foreign_folder(run)  # before the lock: a folder of someone's files gets no lock file either
    # Rank 0 writes the run folder, and holds its lock while it does: a second run into it is refused.
    with folder_lock(run, "run folder") if ctx.is_main else contextlib.nullcontext():
        return _train(config, run, ctx, resume, progress, stop_at)


def check_step_memory(config: RunConfig) -> None:
    """Refuse a batch whose input frames alone would take more than ``MAX_STEP_INPUT_BYTES``."""
    tc, mc = config.train, config.model
    frames = tc.batch_size * (tc.episode_frames if tc.active else tc.clip_length)
    need = frames * 4 * mc.resolution**2 * 4
    if need > MAX_STEP_INPUT_BYTES:
        raise ConfigError(
            f"train.batch_size x train.clip_length: {tc.batch_size} x {tc.clip_length} frames of {mc.resolution} px "
            f"take {need / 2**30:.1f} GiB of input alone (the network's activations many times that); "
            f"the bound is {MAX_STEP_INPUT_BYTES / 2**30:.0f} GiB"
        )


MAX_STEP_INPUT_BYTES = 2 * 2**30


def check_data_parts(train_data: tuple[str, ...], val_data: tuple[str, ...]) -> None:
    """Training reads finished train parts, validation finished val parts; a test part (read once, for the final
    tables), a dataset root (every part below it) or an unfinished part is refused, naming the field."""
    for path in train_data:
        check_part(path, ("train",), "train.train_data")
    for path in val_data:
        part = check_part(path, ("val", "train", "test"), "train.val_data").get("part")
        if part != "val":
            raise ConfigError(
                f"train.val_data: {path} is a {part} part; validate on the val parts (`generate-suite` makes "
                "them), the test parts are read only by `evaluate` for the final tables"
            )


def _train(config: RunConfig, run: Path, ctx, resume: bool, progress: bool, stop_at: int | None) -> TrainResult:
    tc, mc = config.train, config.model
    if not resume:
        resume = same_run_again(run, config, ctx.is_main)
    if resume:
        folder, _ = resume_point(run)  # refused before the data are read
        mc = kept_decoding(mc, folder, ctx.is_main)
        config = dataclasses.replace(config, model=mc)
    if tc.threads:
        torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    check_data_parts(tc.train_data, tc.val_data)
    dataset = ClipDataset(
        list(tc.train_data),
        tc.clip_length,
        mc.max_objects,
        tc.moves,
        spec=mc.input_spec(),
        all_views=tc.active,
        trajectory=tc.trajectory,
        sensor=tc.sensor_noise,
    )
    val_sets = [evaluation_dataset(p, mc.max_objects, mc.input_spec()) for p in tc.val_data]
    model = build_model(mc).to(ctx.device)
    if frozen_scene_model(tc):  # only the Q stream learns: the policy cannot cost the scene model anything
        for name, param in model.named_parameters():
            param.requires_grad_(name.startswith("q_values."))
    if tc.trainable:
        names = [name for name, _ in model.named_parameters()]
        unmatched = [p for p in tc.trainable if not any(n.startswith(p) for n in names)]
        if unmatched:
            raise ConfigError(
                f"train.trainable: {unmatched} name no parameter of this model (its parameters "
                f"begin {sorted({n.split('.')[0] + '.' + n.split('.')[1] for n in names})})"
            )
        for name, param in model.named_parameters():
            param.requires_grad_(param.requires_grad and name.startswith(tuple(tc.trainable)))
        if not any(p.requires_grad for p in model.parameters()):
            raise ConfigError(
                f"train.trainable: {list(tc.trainable)} leaves nothing to train"
                + (" (q_target: rollout trains only q_values.)" if frozen_scene_model(tc) else "")
            )
    optimizer = make_optimizer(model, tc)
    scheduler = make_scheduler(optimizer, tc)
    start, elapsed_before = 0, 0.0
    if tc.init_from and not resume:  # before anything is written: a bad init_from leaves no run folder behind
        own = model.state_dict()  # tensors of another shape (a new pose head's outputs) start fresh too
        given = {
            k: v for k, v in load(tc.init_from).model.state_dict().items() if k not in own or own[k].shape == v.shape
        }
        missing = model.load_state_dict(given, strict=False).missing_keys
        if missing and ctx.is_main:
            print(f"init_from {tc.init_from}: {len(missing)} tensors start fresh ({missing[0]}, ...)", file=sys.stderr)
    if resume:
        start, elapsed_before = load_training_state(run, model, optimizer, scheduler)
        if ctx.is_main:
            truncate_log(run, start)  # steps logged after the checkpoint are trained (and logged) again
    else:
        if ctx.is_main:
            if any((run / name).exists() for name in FOLDERS):
                raise ConfigError(f"{run} already holds a run; pass --resume to continue it or choose another --out")
            clear_leftovers(run)  # a run killed before its first checkpoint: nothing of it can be resumed
            write_config(run, config)
    if not tc.active:
        objective = SupervisedObjective(model)
    elif tc.q_target == "rollout":
        objective = RolloutObjective(model, tc, ctx.rank)
    else:
        objective = ActiveObjective(model, tc, ctx.rank)
    wrapped = DistributedDataParallel(objective) if ctx.distributed else objective

    end = tc.updates if stop_at is None else min(stop_at, tc.updates)
    sampler = UpdateBatchSampler(len(dataset), tc.batch_size, end, tc.seed, start, ctx.rank, ctx.world_size)
    loader = DataLoader(
        dataset,
        batch_sampler=sampler,
        collate_fn=collate,
        num_workers=tc.num_workers,
        persistent_workers=False,
        prefetch_factor=4 if tc.num_workers else None,
        pin_memory=ctx.device.type == "cuda",
    )
    writer = _writer(run, start) if ctx.is_main else None
    bar = _progress(tc.updates, start, progress and ctx.is_main)
    amp = tc.amp and ctx.device.type == "cuda"
    frames_per_step = tc.batch_size * (tc.episode_frames if tc.active else tc.clip_length)
    last: dict[str, Any] = {}
    window_start, window_steps = time.perf_counter(), 0
    run_start = time.perf_counter() - elapsed_before  # wall-clock of the whole run, across resumes
    model.train()
    step = start
    try:
        for step, batch in enumerate(loader, start=start):
            batch = to_device(batch, ctx.device)
            with torch.autocast(device_type="cuda", dtype=torch.bfloat16, enabled=amp):
                losses = wrapped(batch, step)
            optimizer.zero_grad(set_to_none=True)
            losses["loss"].backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(
                model.parameters(), tc.grad_clip if tc.grad_clip > 0 else math.inf
            )
            optimizer.step()
            scheduler.step()
            window_steps += 1
            done = step + 1
            if ctx.is_main and (done % tc.log_every == 0 or done == end):
                elapsed = time.perf_counter() - window_start
                last = {k: float(v.detach()) for k, v in losses.items()}
                last.update(
                    step=done,
                    lr=scheduler.get_last_lr()[0],
                    grad_norm=float(grad_norm),
                    frames_per_s=window_steps * frames_per_step / max(elapsed, 1e-9),
                    minutes=(time.perf_counter() - run_start) / 60,
                )
                _log(run, writer, last)
                window_start, window_steps = time.perf_counter(), 0
                if bar is not None:
                    bar.set_postfix(loss=f"{last['loss']:.3f}", fps=f"{last['frames_per_s']:.0f}")
            if bar is not None:
                bar.update(1)
            if val_sets and (done % tc.val_every == 0 or done == end):
                if ctx.is_main:
                    val = _validate(model, val_sets, tc, ctx.device)
                    _log(run, writer, {"step": done, "minutes": (time.perf_counter() - run_start) / 60, **val})
                    last.update(val)
                    if progress:  # the figures as training goes, above the bar
                        (bar.write if bar is not None else print)(val_line(done, val))
                distributed.barrier(ctx)
            if done % tc.checkpoint_every == 0 or done == end:
                if ctx.is_main:
                    save_checkpoint(run, model, optimizer, scheduler, done, time.perf_counter() - run_start)
                distributed.barrier(ctx)
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
    if ctx.is_main and start < end:
        _plot_curves(run)
    distributed.teardown(ctx)
    return TrainResult(metrics=last, model=model, step=max(step + 1, start) if end > start else start)


def val_line(step: int, val: dict[str, float]) -> str:
    """One line of validation figures: ``step 500 val: clear/position_to_class 0.912, ...``."""
    shown = ", ".join(f"{k.removeprefix('val/')} {v:.3f}" for k, v in sorted(val.items()) if isinstance(v, float))
    return f"step {step} val: {shown}"


def frozen_scene_model(tc: TrainConfig) -> bool:
    """Policy training on a frozen scene model (``train.q_target: rollout``)."""
    return tc.active and tc.q_target == "rollout"


def val_labels(paths: tuple[str, ...]) -> list[str]:
    """The name each val part's metrics are logged under: its split (``occluded`` for
    ``data/cpu-small/occluded/val``), with as many folders above it as tell the parts apart
    (``cpu-small/occluded`` and ``free/occluded``)."""
    parents = [Path(p).resolve().parent.parts for p in paths]
    for depth in range(1, max((len(p) for p in parents), default=1) + 1):
        labels = ["/".join(p[-depth:]) for p in parents]
        if len(set(labels)) == len(labels):
            return labels
    return [str(p) for p in paths]


def _validate(
    model: SceneModel, val_sets: list[ClipDataset], tc: TrainConfig, device: torch.device
) -> dict[str, float]:
    """The evaluation's metrics on the first ``val_scenes`` scenes of every val part (not for a frozen scene
    model: they cannot change); for active runs also the greedy policy's success after frame 5 and averaged
    over frames 2 to ``episode_frames``, on ``val_scenes`` episodes of ``evaluate-active``."""
    out = {}
    for path, dataset, label in zip(tc.val_data, val_sets, val_labels(tc.val_data), strict=True):
        if not frozen_scene_model(tc):
            items = evaluation_items(min(tc.val_scenes, len(dataset)), seed=tc.seed + 1)
            for name, (num, den) in score_dataset(model, dataset, items, device).items():
                value = ratio(num, den)  # the metric as evaluate has it: a histogram's median too (evaluate.metrics)
                out[f"val/{label}/{name}"] = value if math.isfinite(value) else 0.0  # no question asked: 0
        if tc.active:
            from activescene.active.policies import GreedyQ
            from activescene.evaluate.active import run_episodes

            was = model.training
            model.eval()
            with torch.no_grad():
                success = run_episodes(model, path, [GreedyQ()], tc.val_scenes, tc.episode_frames, device=str(device))[
                    "greedy"
                ]["success"]
            model.train(was)
            out[f"val/{label}/greedy_frame5"] = float(success[:, min(4, tc.episode_frames - 1)].mean())
            out[f"val/{label}/greedy_mean"] = float(success[:, 1:].mean())
    return out


def _writer(run: Path, start: int):
    from torch.utils.tensorboard import SummaryWriter

    if (run / "tb").is_symlink():  # a link the run did not make: replaced, never written through
        (run / "tb").unlink()
    # purge_step: TensorBoard drops the events a resumed run logs again after its checkpoint.
    return SummaryWriter(str(run / "tb"), purge_step=start if start else None)


def _log(run: Path, writer, record: dict[str, Any]) -> None:
    step = record["step"]
    if writer is not None:
        for key, value in record.items():
            if key != "step":
                tag = key if "/" in key else ("train/" + key if key in TRAIN_STATS else "loss/" + key)
                writer.add_scalar(tag, value, step)
        writer.flush()
    with open(run / "log.jsonl", "a") as f:
        f.write(json.dumps(record) + "\n")


TRAIN_STATS = {"lr", "grad_norm", "frames_per_s", "minutes", "epsilon", "mean_return"}
"""Logged numbers that are not losses; every other key of a log record without a "/" is one."""


def _loss_keys(records: list[dict[str, Any]]) -> list[str]:
    return sorted({k for r in records for k in r if "/" not in k and k != "step" and k not in TRAIN_STATS})


def _progress(total: int, start: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=start, desc="train", unit="step", file=sys.stderr, smoothing=0.05)


def _plot_curves(run: Path) -> None:
    """curves.png: every stream's training loss and every validation metric against the step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from activescene.data.show import save_figure

    records = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines() if line.strip()]
    losses = [r for r in records if "loss" in r]
    vals = [r for r in records if any(k.startswith("val/") for k in r)]
    fig, axes = plt.subplots(1, 2 if vals else 1, figsize=(13 if vals else 7, 4.5), squeeze=False)
    ax = axes[0, 0]
    for key in _loss_keys(losses):
        points = [(r["step"], r[key]) for r in losses if key in r]
        if points:
            ax.plot(*zip(*points, strict=True), label=key, lw=1.5 if key == "loss" else 1)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_title("training losses")
    ax.legend(fontsize=7)
    if vals:
        ax = axes[0, 1]
        for key in sorted({k for r in vals for k in r if k.startswith("val/")}):
            points = [(r["step"], r[key]) for r in vals if key in r]
            ax.plot(*zip(*points, strict=True), marker="o", ms=3, label=key.removeprefix("val/"))
        ax.set_xlabel("step")
        ax.set_title("validation (accuracy / success rate; class_to_position in m)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, run / "curves.png", what="", dpi=110)
