"""``activescene calibrate``: choose a trained model's decision rules on val parts (``--rule``, ``RULES``).

``list-threshold`` (the default, below), ``pose-sigma`` (how far a model with odometry trusts its own pose
estimates, ``pose_sigma_curve``) and ``register`` (scan matching on or off, ``register_curve``): each scores the
evaluation protocol's clips of val parts with every candidate, prints the table and with ``--write`` keeps the
best in the model's ``model.json`` (``set_decoding``). The listing threshold:

The enumerate stream lists objects until its has-more probability drops below
a threshold. The thesis stops at 0.5, but a detector's confidences are rarely
calibrated (``scene_map``'s objectness is trained with CenterNet's focal loss,
which keeps them low), so the threshold is a decoding choice to make on
held-out scenes, like a detector's score threshold: never on the test part.
``listing_curve`` scores the evaluation protocol's clips (docs/evaluation.md)
at every candidate threshold from one forward pass; ``set_list_threshold``
writes the choice into the model's ``model.json`` (``model.list_threshold``)
and re-writes its checksums, so every later listing (``evaluate``,
``evaluate-active``, ``Scene.objects``, the environments) uses it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from activescene.config import from_dict, set_dotted, to_dict
from activescene.data.clips import collate, evaluation_dataset, evaluation_items
from activescene.data.read import check_part
from activescene.devices import resolve_device
from activescene.errors import ConfigError
from activescene.models.config import ModelConfig
from activescene.models.io import model_folder, read_model_config, replace_config
from activescene.models.model import SceneModel
from activescene.progress import bar

DECODING_FIELDS = {"list_threshold", "scene_map.pose_sigma", "scene_map.register", "q_margin"}
"""Model config fields that are decision rules, not weights: chosen on val after training (``set_decoding``)."""
RULES = ("list-threshold", "pose-sigma", "register")
"""The decision rules ``activescene calibrate --rule`` chooses."""
POSE_SIGMAS = (None, (), (2.0, 0.05), (5.0, 0.1), (10.0, 0.2), (20.0, 0.4))
"""``pose-sigma`` candidates (heading degrees, foot-point metres): None, no odometry (each frame by its own
estimate, for reference only); ``()``, pure dead reckoning; else the Kalman filter's estimate errors."""
REGISTER_CANDIDATES = ((0.5, 0.05), (0.7, 0.05), (0.85, 0.05), (0.7, 0.08))
"""``register`` candidates (least share of points matched, distance cap in metres) beside scan matching off."""
REGISTER_STREAMS = ("position_to_class", "enumerate", "class_to_position")
THRESHOLDS = (0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.7)
"""The candidate thresholds ``calibrate`` tries (0.5, the thesis's, among them)."""


@torch.no_grad()
def listing_curve(
    model: SceneModel,
    data: Path | str | list,
    thresholds: tuple[float, ...] = THRESHOLDS,
    max_scenes: int | None = None,
    batch_size: int = 25,
    seed: int = 0,
    device: str | torch.device = "cpu",
    progress: bool = False,
) -> dict[str, Any]:
    """Enumerate success (docs/evaluation.md) on the evaluation clips of one or more val parts (pooled over
    their scenes) at each threshold, and the best one (ties: the one nearest 0.5). The listing at every
    threshold comes from the same forward pass."""
    parts = [Path(p) for p in data] if isinstance(data, list | tuple) else [Path(data)]
    for part in parts:
        check_part(part, ("val",), "--data")
    if len({p.resolve() for p in parts}) < len(parts):
        raise ConfigError(f"--data: a part named twice ({', '.join(map(str, parts))}); name each val part once")
    if "enumerate" not in model.streams:
        raise ConfigError("calibrate: this model has no enumerate stream, so no listing to calibrate")
    if not thresholds or any(not 0 < t < 1 for t in thresholds):
        raise ConfigError(f"calibrate: thresholds must lie in (0, 1), got {list(thresholds)}")
    device = resolve_device(device)
    mc = model.config
    stream = model.streams["enumerate"]
    model.eval()
    rates = [[] for _ in thresholds]
    total = 0
    for part in parts:
        dataset = evaluation_dataset(part, mc.max_objects, mc.input_spec())
        n = len(dataset) if max_scenes is None else min(max_scenes, len(dataset))
        items = evaluation_items(n, seed)
        total += n
        with bar(n, f"calibrate {part.parent.name}/{part.name}", progress, "scene") as shown:
            for i in range(0, n, batch_size):
                clips = collate([dataset[it] for it in items[i : i + batch_size]])
                batch = {k: v.to(device) for k, v in clips.items()}
                emb = model.embed_batch(batch)[:, -1]
                pred = stream(model.read(emb[:, None]), batch)
                for j, t in enumerate(thresholds):
                    rates[j].append(stream.success_rates(pred, batch, -1, t).numpy())
                shown.update(len(batch["frames"]))
    success = [float(np.concatenate(r).mean()) for r in rates]
    best = max(range(len(thresholds)), key=lambda j: (round(success[j], 6), -abs(thresholds[j] - 0.5)))
    return {
        "data": ", ".join(str(p) for p in parts),
        "scenes": total,
        "thresholds": list(thresholds),
        "success": success,
        "best": thresholds[best],
        "current": mc.list_threshold,
    }


def check_writable(path: Path | str) -> None:
    """Refuse, before any work, to write into a model bundled with the package (``set_list_threshold``)."""
    from activescene.models.io import bundled_path

    folder = model_folder(path)
    if bundled_path("x").parent.resolve() in folder.resolve().parents:
        raise ConfigError(
            f"{path}: a model bundled with the package; --write would change what every user's "
            "load_model gives. Copy it (cp -r) and calibrate the copy, or pass --force"
        )


def set_list_threshold(path: Path | str, threshold: float, force: bool = False) -> Path:
    """Write ``model.list_threshold`` into a model folder's (or a run's newest checkpoint's) ``model.json``
    and re-write its ``checksums.json`` (same files, same step); returns the folder. A model bundled with the
    package is changed only with ``force`` (it is what every user's ``load_model`` gives)."""
    return set_decoding(path, {"list_threshold": float(threshold)}, force)


def set_decoding(path: Path | str, fields: dict[str, Any], force: bool = False, step: int | None = None) -> Path:
    """Write decision rules (model config fields that change no weight, by their dotted names under ``model``:
    ``list_threshold``, ``scene_map.pose_sigma``, ``q_margin``) into a model folder's (or a run's newest
    checkpoint's) ``model.json`` and re-write its checksums; returns the folder. Refused for a bundled model
    unless ``force``, as ``set_list_threshold``; with ``step``, the step of the weights the rule was chosen for,
    refused if the run's newest checkpoint is another (a training went on meanwhile)."""
    if not set(fields) <= DECODING_FIELDS:
        raise ConfigError(
            f"only decision rules are set on a trained model ({sorted(DECODING_FIELDS)}), got {sorted(fields)}"
        )
    if not force:
        check_writable(path)
    folder = model_folder(path)
    config = read_model_config(folder)
    data = to_dict(config)
    for key, value in fields.items():
        set_dotted(data, key, value)
    new = from_dict(ModelConfig, data)
    new.validate()
    run = Path(path)
    if (run / "checkpoint").is_dir():  # a run: a training that holds it would replace the checkpoint under us
        from activescene.locks import folder_lock
        from activescene.models.io import find_checkpoint

        with folder_lock(run, "run folder"):
            found = find_checkpoint(run)  # the newest now, which a training may have written since the read above
            folder = folder if found is None else found[0]
            if step is not None and found is not None and found[1] != step:
                raise ConfigError(
                    f"{run}: the rule was chosen for the weights of step {step}, its newest checkpoint "
                    f"is now step {found[1]}; calibrate again"
                )
            replace_config(folder, new)
        return folder
    replace_config(folder, new)  # a kill at any moment leaves a folder that loads, with the old rule or the new
    return folder


@torch.no_grad()
def pose_sigma_curve(
    model: SceneModel,
    parts: list[Path | str],
    sigmas: list[tuple[float, ...] | None],
    max_scenes: int = 100,
    seed: int = 0,
    progress: bool = False,
    odometry_noise: float | None = None,
) -> dict[str, Any]:
    """Position -> class and enumerate success (docs/evaluation.md, the last of the evaluation clip's frames) on
    the first ``max_scenes`` scenes of each val part, for a model that takes odometry placed with each candidate
    ``pose_sigma`` (``()``: pure dead reckoning; ``None``: no odometry, each frame placed by its own estimate, for
    reference), and the best ``pose_sigma`` by position -> class averaged over the parts. The clips (odometry
    errors included: ``odometry_noise``, the model's own unless given; 0 is the exact motion) are the same for
    every candidate."""
    import dataclasses

    from activescene.evaluate.scoring import score_dataset

    if not model.config.scene_map.odometry:
        raise ConfigError("pose_sigma weighs a model's pose estimates against its odometry; this model takes none")
    for part in parts:
        check_part(part, ("val",), "--data")
    mc, encoder = model.config, model.encoder
    spec = mc.input_spec() if odometry_noise is None else replace(mc.input_spec(), odometry_noise=odometry_noise)
    model.eval()
    data = [evaluation_dataset(part, mc.max_objects, spec) for part in parts]
    rows, scored = {}, {}
    try:
        with bar(len(sigmas) * len(parts), "pose_sigma", progress, "part") as shown:
            for sigma in sigmas:
                # None: embed_batch passes no motion, so every frame is placed by its own estimate.
                # (and no scan matching, which corrects the placement by odometry)
                placing = (
                    dict(odometry=False, pose_sigma=(), register=False)
                    if sigma is None
                    else dict(pose_sigma=tuple(sigma))
                )
                config = dataclasses.replace(mc, scene_map=dataclasses.replace(mc.scene_map, **placing))
                config.validate()
                model.config = encoder.config = config
                row = {}
                for part, dataset in zip(parts, data, strict=True):
                    items = evaluation_items(min(max_scenes, len(dataset)), seed)
                    scored[str(part)] = len(items)
                    scores = score_dataset(model, dataset, items, next(model.parameters()).device)
                    row[str(part)] = {
                        name: float(scores[name][0].sum() / max(scores[name][1].sum(), 1e-9))
                        for name in ("position_to_class", "enumerate")
                    }
                    shown.update()
                rows[None if sigma is None else tuple(sigma)] = row
    finally:
        model.config = encoder.config = mc
    candidates = [s for s in rows if s is not None]
    best = max(candidates, key=lambda s: np.mean([r["position_to_class"] for r in rows[s].values()]), default=None)
    return {
        "sigmas": [None if s is None else list(s) for s in rows],
        "rows": list(rows.values()),
        "best": None if best is None else list(best),
        "scenes": max(scored.values()),
        "scored": scored,
        "odometry_noise": spec.odometry_noise,
    }


def curve_table(curve: dict[str, Any]) -> str:
    """The curve as a markdown table, the best threshold marked."""
    lines = [
        f"Enumerate success on {curve['scenes']} scenes of {curve['data']} (evaluation clips, last frame; "
        "per scene correct / (correct + wrong + duplicates + missed), docs/evaluation.md):",
        "",
        "| threshold | success |",
        "|---|---|",
    ]
    for t, s in zip(curve["thresholds"], curve["success"], strict=True):
        mark = " (best)" if t == curve["best"] else (" (current)" if t == curve["current"] else "")
        lines.append(f"| {t:.2f}{mark} | {s:.3f} |")
    if curve["best"] in (min(curve["thresholds"]), max(curve["thresholds"])):
        lines += [
            "",
            f"note: the best threshold, {curve['best']}, is at the edge of the thresholds tried: the best "
            "may lie beyond them (few scenes, or an untrained model)",
        ]
    return "\n".join(lines)


def pose_sigma_table(curve: dict[str, Any]) -> str:
    """``pose_sigma_curve``'s figures as a markdown table, one column per val part, the best marked."""
    names = [Path(p).parent.parent.name + "/" + Path(p).parent.name for p in curve["rows"][0]]
    motion = (
        "the exact motion" if curve["odometry_noise"] == 0 else f"odometry with its error ({curve['odometry_noise']:g})"
    )
    lines = [
        f"Position -> class / enumerate on the first {curve['scenes']} scenes of each val part, the last of the "
        f"evaluation clip's 18 frames ({motion}):",
        "",
        "| pose_sigma (deg, m) | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for sigma, row in zip(curve["sigmas"], curve["rows"], strict=True):
        label = (
            "no odometry: each frame's own estimate"
            if sigma is None
            else "dead reckoning"
            if not sigma
            else f"{sigma[0]:g}, {sigma[1]:g}"
        )
        cells = [f"{r['position_to_class']:.3f} / {r['enumerate']:.3f}" for r in row.values()]
        mark = " (best)" if sigma == curve["best"] else ""
        lines.append(f"| {label}{mark} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@torch.no_grad()
def register_curve(
    model: SceneModel,
    parts: list[Path | str],
    candidates: tuple[tuple[float, float], ...] = REGISTER_CANDIDATES,
    max_scenes: int = 200,
    progress: bool = False,
) -> dict[str, Any]:
    """Position -> class, enumerate success and class -> position error (the last of the evaluation clip's
    frames) on the first ``max_scenes`` scenes of each val part, for a model with odometry without scan matching
    (``off``) and with it at each candidate (least overlap, distance cap: ``models.registration``'s constants,
    set for the sweep and restored after). ``best``: the row of the highest position -> class averaged over the
    parts (``off`` on a tie); ``register``: whether scan matching is on in it."""
    import dataclasses

    from activescene.evaluate.scoring import score_split
    from activescene.models import registration

    if not model.config.scene_map.odometry:
        raise ConfigError("scan matching corrects the placement by odometry; this model takes none")
    for part in parts:
        check_part(part, ("val",), "--data")
    mc, encoder = model.config, model.encoder
    kept = registration.MIN_OVERLAP, registration.CAP
    rows: list[dict[str, Any]] = []
    scored: dict[str, int] = {}
    model.eval()
    try:
        with bar((1 + len(candidates)) * len(parts), "register", progress, "part") as shown:
            for candidate in (None, *candidates):
                if candidate is not None:
                    registration.MIN_OVERLAP, registration.CAP = (float(x) for x in candidate)
                placing = dataclasses.replace(mc.scene_map, register=candidate is not None)
                config = dataclasses.replace(mc, scene_map=placing)
                model.config = encoder.config = config
                row = {}
                for part in parts:
                    scores = score_split(model, part, 0, max_scenes)
                    scored[str(part)] = len(scores["position_to_class"][1])
                    row[str(part)] = {
                        s: float(np.sum(scores[s][0]) / max(np.sum(scores[s][1]), 1e-9)) for s in REGISTER_STREAMS
                    }
                    shown.update()
                rows.append({"candidate": None if candidate is None else list(candidate), "parts": row})
    finally:
        registration.MIN_OVERLAP, registration.CAP = kept
        model.config = encoder.config = mc
    mean = [np.mean([r["position_to_class"] for r in row["parts"].values()]) for row in rows]
    best = max(range(len(rows)), key=lambda i: (round(float(mean[i]), 6), -i))
    return {
        "rows": rows,
        "best": rows[best]["candidate"],
        "register": rows[best]["candidate"] is not None,
        "scenes": max(scored.values()),
        "scored": scored,
        "constants": list(kept),
    }


def register_table(curve: dict[str, Any]) -> str:
    """``register_curve``'s figures as a markdown table, the best row marked."""
    parts = list(curve["rows"][0]["parts"])
    lines = [
        "| scan matching | " + " | ".join(f"{part}: {s}" for part in parts for s in REGISTER_STREAMS) + " |",
        "|---" * (1 + len(parts) * len(REGISTER_STREAMS)) + "|",
    ]
    for row in curve["rows"]:
        c = row["candidate"]
        label = "off" if c is None else f"overlap {c[0]:g}, cap {c[1]:g} m"
        label += " (best)" if c == curve["best"] else ""
        cells = [f"{row['parts'][part][s]:.3f}" for part in parts for s in REGISTER_STREAMS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
