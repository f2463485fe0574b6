"""Command-line front: ``activescene generate | generate-suite | verify | show | train | evaluate |
evaluate-active | gate | train-greedy | search-plan | demo | few-shot | calibrate | bundle``.

Holds no logic beyond turning arguments into configs and calls.
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import json
import sys
from pathlib import Path

from activescene.errors import ActivesceneError, ConfigError
from activescene.scene.types import PARTS, SPLITS
from activescene.version import __version__


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def path_arg(text: str) -> Path:
    """An argparse type: a path, never empty (``''`` would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty one")
    return Path(text)


def nonempty(text: str) -> str:
    """An argparse type: a name, never empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a name, got an empty one")
    return text


def count_int(text: str) -> int:
    """An argparse type: an integer of at least 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {value}")
    return value


def device_name(text: str):
    """An argparse type: any device ``activescene.devices.resolve_device`` takes (``cpu``, ``cpu:0``, ``cuda``,
    ``cuda:N``, ``mps``, ``auto``) -> its ``torch.device``, refused when malformed or not on this machine."""
    from activescene.devices import resolve_device

    try:
        return resolve_device(text)
    except ConfigError as exc:  # argparse would hide a ValueError's message behind "invalid value"
        raise argparse.ArgumentTypeError(str(exc)) from None


DEVICE_HELP = "cpu (default), cuda, cuda:N, mps or auto (CUDA, else MPS, else the CPU)"


def _dataset_config(args: argparse.Namespace, split: str | None = None):
    """The dataset config of ``--config`` and the options; ``split`` cluttered takes the lattice rig (and its
    number of views) unless ``--rig`` or ``--views`` say otherwise."""
    from activescene.data.config import DatasetConfig
    from activescene.data.generate import load_config_file

    config = load_config_file(args.config) if args.config else DatasetConfig()
    camera = config.scene.camera
    if args.resolution is not None:
        camera = dataclasses.replace(camera, width=args.resolution, height=args.resolution)
    rig = args.rig or ("lattice" if split == "cluttered" and camera.rig == "ring" else None)
    if rig is not None:
        camera = dataclasses.replace(camera, rig=rig)
    if args.views is not None:
        camera = dataclasses.replace(camera, views=args.views)
    elif camera.rig == "lattice":
        camera = dataclasses.replace(camera, views=camera.lattice_views)
    scene = dataclasses.replace(config.scene, camera=camera)
    if args.walls is not None:
        scene = dataclasses.replace(scene, walls=args.walls)
    changes = {"backend": args.renderer, "samples": args.samples, "denoise": args.denoise}
    if args.appearance is not None:
        from activescene.render.appearance import PRESETS

        changes["appearance"] = PRESETS[args.appearance]
    render = dataclasses.replace(config.render, **{k: v for k, v in changes.items() if v is not None})
    spp = config.scenes_per_shard if args.scenes_per_shard is None else args.scenes_per_shard
    config = dataclasses.replace(config, scene=scene, render=render, scenes_per_shard=spp)
    config.validate()
    return config


def _add_dataset_options(p: argparse.ArgumentParser) -> None:
    from activescene.render.appearance import PRESETS
    from activescene.render.base import RENDERERS  # the backends' registry: its names are the choices
    from activescene.scene.config import RIGS
    from activescene.scene.world import WALLS

    p.add_argument("--out", required=True, type=path_arg, help="dataset root; parts go to OUT/SPLIT/PART/")
    p.add_argument("--config", type=path_arg, help="YAML/JSON file overriding DatasetConfig defaults")
    p.add_argument("--resolution", type=positive_int, help="image width and height in pixels (default 128)")
    p.add_argument("--views", type=positive_int, help="views per scene (default 36)")
    p.add_argument("--rig", choices=list(RIGS), help="where the views stand: ring (default, the thesis's), free "
                   "(every view its own pose), path (a smooth drive around the room) or lattice (a grid of foot "
                   "points x headings; the cluttered split's default); docs/world.md")  # fmt: skip
    p.add_argument("--walls", choices=list(WALLS), help="coloured (default, four colours: the thesis's) or uniform "
                   "(all one grey)")  # fmt: skip
    p.add_argument(
        "--renderer", choices=list(RENDERERS),
        help="rendering backend: opengl (default, fast), raycast (exact, slow), blender (Cycles; needs the extra)",
    )  # fmt: skip
    p.add_argument("--appearance", choices=list(PRESETS), help="the look: plain (default; the config's "
                   "render.appearance) or randomised (every scene its own light, shadows, exposure, albedo and "
                   "noise, the bundled models' training data; opengl; docs/renderers.md)")  # fmt: skip
    p.add_argument("--samples", type=positive_int, help="Cycles samples per pixel (blender; default 16)")
    p.add_argument("--denoise", action="store_true", default=None, help="denoise Cycles' colour (blender)")
    p.add_argument("--scenes-per-shard", type=positive_int, help="scenes per tar shard (default 100)")
    p.add_argument("--workers", type=positive_int, default=1, help="rendering processes (default 1)")
    p.add_argument("--seed", type=count_int, default=0, help="base seed of the dataset (default 0)")
    p.add_argument("--shards", help="only these shards: '0-9,12' or 'I/N' (every shard k with k %% N == I)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _summary(manifest: dict) -> str:
    done = manifest["scenes_written"]
    rate = manifest["_generated"] / manifest["_elapsed_s"] if manifest["_elapsed_s"] > 0 else 0.0
    views = manifest["config"]["scene"]["camera"]["views"]
    state = "complete" if manifest["complete"] else f"{len(manifest['shards'])}/{manifest['num_shards']} shards"
    return (
        f"{manifest['split']}/{manifest['part']}: {done} scenes on disk ({state}), "
        f"{manifest['bytes'] / max(done, 1) / 1e6:.3f} MB/scene; this run {manifest['_generated']} scenes "
        f"in {manifest['_elapsed_s']:.1f} s ({rate:.2f} scenes/s, {rate * views:.0f} images/s)"
    )


def cmd_generate(args: argparse.Namespace) -> int:
    from activescene.data.generate import generate

    config = _dataset_config(args, args.split)
    manifest = generate(
        args.out, args.split, args.part, args.scenes, config, args.seed, args.workers, args.shards, not args.quiet
    )
    print(_summary(manifest))
    strangers = _warn_strangers(manifest)
    print(f"wrote {Path(args.out) / args.split / args.part}")
    return 1 if strangers else 0


def cmd_generate_suite(args: argparse.Namespace) -> int:
    from activescene.data.generate import generate, plan_part

    config = _dataset_config(args)
    counts = {"train": args.train, "val": args.val, "test": args.test}
    if not any(counts.values()):
        raise ConfigError("generate-suite: --train, --val and --test are all 0; nothing to generate")
    for split in ("clear", "occluded"):  # every part's checks before the first scene is rendered
        for part, count in counts.items():
            if count:
                plan_part(args.out, split, part, count, config, args.seed, args.workers, args.shards, f"--{part}")
    strangers = 0
    for split in ("clear", "occluded"):
        for part, count in (("train", args.train), ("val", args.val), ("test", args.test)):
            if count == 0:
                continue
            manifest = generate(
                args.out, split, part, count, config, args.seed, args.workers, args.shards, not args.quiet
            )
            print(_summary(manifest))
            strangers += _warn_strangers(manifest)
    print(f"wrote {args.out}")
    return 1 if strangers else 0


def _warn_strangers(manifest: dict) -> int:
    """Warn of each ``.tar`` in a part's folder that is no shard of it (never removed); how many."""
    for stranger in manifest.get("_strangers", []):
        print(f"warning: {stranger}: a shard that is no shard of this part (verify reports it); move it away",
              file=sys.stderr)  # fmt: skip
    return len(manifest.get("_strangers", []))


def cmd_verify(args: argparse.Namespace) -> int:
    from activescene.data.verify import verify

    report = verify(args.path, progress=not args.quiet and sys.stderr.isatty())  # a bar on a terminal only
    for problem in report.problems:
        print(f"FAIL {problem}")
    status = "OK" if report.ok else f"{len(report.problems)} problem(s)"
    print(f"{args.path}: {report.shards} shards, {report.scenes} scenes checked: {status}")
    return 0 if report.ok else 1


def cmd_show(args: argparse.Namespace) -> int:
    from activescene.data.read import read_scene, read_scenes
    from activescene.data.show import contact_sheet

    if args.rerun:
        from activescene.viewer import check_rrd_path, rerun_sdk

        check_rrd_path(args.rerun)
        rerun_sdk()  # the SDK is there before the scene is read
    record = read_scene(args.path, args.scene) if args.scene else next(iter(read_scenes(args.path)))
    if args.rerun:
        from activescene.viewer import open_command, record_scene

        print(f"wrote {record_scene(record, args.rerun)} (open it with: {open_command(args.rerun)})")
        if args.out is None:
            return 0
    out = args.out or Path(f"{record.key}.png")
    print(f"wrote {contact_sheet(record, out)}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from activescene.demo import run_demo
    from activescene.locks import make_folder
    from activescene.query import load_model

    make_folder(args.out, create=False)  # before the model loads: a bad --out fails at once
    if args.rerun:
        from activescene.viewer import check_rrd_path, rerun_sdk

        check_rrd_path(args.rerun)
        rerun_sdk()
    result = run_demo(load_model(args.model), Path(args.out) / "demo.png", args.seed, rerun=args.rerun)
    print("\n".join(result.answers))
    print(f"picture: {result.picture.resolve()}")
    if args.rerun:
        from activescene.viewer import open_command

        print(f"3D recording: {Path(args.rerun).resolve()} (open it with: {open_command(args.rerun)})")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from activescene.evaluate.calibrate import curve_table, listing_curve, set_list_threshold
    from activescene.models.io import load

    if args.write and not args.force:  # refused before the work, not after it
        from activescene.evaluate.calibrate import check_writable

        check_writable(args.model)
    model = load(args.model, args.device).model
    curve = listing_curve(model, args.data, max_scenes=args.max_scenes, device=args.device, progress=not args.quiet)
    print(curve_table(curve))
    if args.write:
        folder = set_list_threshold(args.model, curve["best"], force=args.force)
        print(f"wrote model.list_threshold {curve['best']} into {folder / 'model.json'} (checksums re-written)")
    else:
        print(f"best threshold {curve['best']} (the model has {curve['current']}); --write stores it in the model")
    return 0


def cmd_bundle(args: argparse.Namespace) -> int:
    from activescene.bundle import bundle

    folder = bundle(args.run, args.name, args.evaluation, args.train_command, force=args.force)
    print(f"bundled {args.run} as {args.name!r} in {folder}")
    return 0


def cmd_few_shot(args: argparse.Namespace) -> int:
    from activescene.fewshot import few_shot, from_scratch, markdown_rows, task_from_spec
    from activescene.query import load_model

    if args.split not in SPLITS:
        raise ConfigError(f"--split: expected one of {SPLITS}, got {args.split!r}")
    if args.test_part not in ("test", "val"):
        raise ConfigError(f"--test-part: expected test or val, got {args.test_part!r}")
    task = task_from_spec(args.task, args.classes)
    if args.save:
        from activescene.fewshot import check_head_folder

        check_head_folder(args.save)  # before the work
    model = load_model(args.model).network
    train = Path(args.data) / args.split / "train"
    test = Path(args.data) / args.split / args.test_part
    head = few_shot(model, task, train, test, args.train_scenes, args.test_scenes, args.steps, seed=args.seed,
                    head=args.head, progress=not args.quiet)  # fmt: skip
    results = [head.result]
    if "warning" in head.result:
        print(f"note: {head.result['warning']}", file=sys.stderr)
    if args.save:
        print(f"saved the head in {head.save(args.save)} (activescene.load_head)")
    if args.baseline_steps:
        results.append(from_scratch(load_model(args.model).network, task, train, test, args.train_scenes,
                                    args.test_scenes, args.baseline_steps, seed=args.seed, head=args.head,
                                    progress=not args.quiet))  # fmt: skip
    table = markdown_rows(results)
    print(table)
    if args.out:
        import json

        from activescene.data.shards import atomic_write_text
        from activescene.locks import make_folder

        out = make_folder(args.out)
        atomic_write_text(out / f"{task.name}.json", json.dumps({"model": args.model, "results": results}, indent=1)
                          + "\n")  # fmt: skip
        atomic_write_text(out / f"{task.name}.md", table + "\n")
        print(f"wrote {out / (task.name + '.json')} and {out / (task.name + '.md')}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from activescene.train.checkpoint import read_config
    from activescene.train.config import load_run_config
    from activescene.train.loop import train

    if args.resume:
        if args.config or args.overrides:
            raise ActivesceneError("--resume continues a run with its own config.json; drop --config and overrides")
        config, run = read_config(args.resume), args.resume
    else:
        config = load_run_config(args.config, args.overrides)
        run = args.out
    if args.print_config:
        from activescene.config import describe

        print("\n".join(describe(config)))
        return 0
    last = train(config, run, resume=bool(args.resume), progress=not args.quiet, stop_at=args.stop_at).metrics
    if last:
        print(f"step {last.get('step')}: loss {last.get('loss', float('nan')):.4f}; run folder {run}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from activescene.evaluate.report import evaluate_run, markdown_tables, write_report
    from activescene.locks import make_folder

    if args.out:  # before the evaluation: a bad --out fails at once, not after it
        make_folder(args.out, create=False)
    if args.combine:
        if args.out is None:
            raise ConfigError("--combine writes the joined tables to --out DIR; name it")
        from activescene.evaluate.combine import combine_runs

        metrics, tables = combine_runs(args.runs, args.out)
        print(tables.read_text())
        print(f"wrote {metrics} and {tables}")
        return 0
    if args.data is None:
        raise ConfigError("--data: name the dataset root or the part to evaluate on")
    if args.part is not None and (Path(args.data) / "manifest.json").exists():
        raise ConfigError(f"--part {args.part}: {args.data} is one part already (--part picks SPLIT/PART under a "
                          "dataset root); drop --part or name the root")  # fmt: skip
    args.part = args.part or "test"
    if args.against is not None:
        if args.paired:
            raise ConfigError("--against compares one model on two renderings, --paired two models on one: pick one")
        from activescene.data.shards import atomic_write_text
        from activescene.evaluate.combine import paired_table, rendering_rows

        tables, record = [], []
        for run in args.runs:
            rows = rendering_rows(run, args.data, args.against, args.max_scenes, args.bootstrap, args.seed,
                                  args.device)  # fmt: skip
            tables.append(paired_table(f"{run} on {args.data}", f"on {args.against}", "the same scenes", rows))
            record.append({"run": str(run), "data": str(args.data), "against": str(args.against), "rows": rows})
        print("\n\n".join(tables))
        if args.out:
            folder = make_folder(args.out)
            atomic_write_text(folder / "renderings.md", "\n\n".join(tables) + "\n")
            atomic_write_text(folder / "renderings.json", json.dumps(record, indent=1) + "\n")
            print(f"wrote {folder / 'renderings.md'} and {folder / 'renderings.json'}")
        return 0
    if args.paired:
        if len(args.runs) != 2:
            raise ConfigError(f"--paired compares two runs, A and B; got {len(args.runs)}")
        from activescene.data.shards import atomic_write_text
        from activescene.evaluate.combine import paired_rows, paired_table

        rows = paired_rows(*args.runs, args.data, args.max_scenes, args.bootstrap, args.seed, args.device)
        table = paired_table(*args.runs, args.data, rows)
        print(table)
        if args.out:
            folder = make_folder(args.out)
            record = {"a": str(args.runs[0]), "b": str(args.runs[1]), "data": str(args.data), "rows": rows}
            atomic_write_text(folder / "paired.md", table + "\n")
            atomic_write_text(folder / "paired.json", json.dumps(record, indent=1) + "\n")
            print(f"wrote {folder / 'paired.md'} and {folder / 'paired.json'}")
        return 0
    results = []
    sensor = None if args.sensor_noise == "none" else args.sensor_noise
    for run in args.runs:  # each run folder's own tables go to RUN/eval: never through a link planted there
        own = Path(run) / ("eval" if sensor is None else f"eval-{sensor}")
        if Path(run).is_dir() and own.is_symlink():
            raise ConfigError(f"{own}: is a symbolic link; evaluate writes a run's own tables there and does not "
                              "follow links it did not make: remove it (or pass --out DIR for the tables)")  # fmt: skip
    for run in args.runs:
        result = evaluate_run(run, args.data, args.batch_size, args.bootstrap, args.seed, args.workers,
                              args.device, args.max_scenes, args.part, args.allow_incomplete,
                              progress=not args.quiet, sensor=sensor)  # fmt: skip
        if Path(run).is_dir():  # a run or model folder of the user's; a bundled name's tables go to --out only
            write_report([result], Path(run) / ("eval" if sensor is None else f"eval-{sensor}"))
        results.append(result)
    if args.out:
        metrics, tables = write_report(results, args.out)
        print(f"wrote {metrics} and {tables}")
    print(markdown_tables(results))
    return 0


def cmd_evaluate_active(args: argparse.Namespace) -> int:
    from activescene.evaluate.active import write_active_report
    from activescene.locks import make_folder
    from activescene.models.io import bundled_path

    if args.out:  # before the episodes: a bad --out fails at once, not after them
        make_folder(args.out, create=False)
    explicit = args.policies is not None
    rig = _part_rig(args.data)
    if rig == "lattice":  # seek and census where looking decides (docs/active.md)
        from activescene.active.greedy import find_scorer, load_scorer
        from activescene.evaluate.lattice import evaluate_lattice
        from activescene.query import load_model

        wanted = not explicit or "greedy" in args.policies  # a policy file is read only when greedy will run
        found = find_scorer(args.run, args.task) if wanted else None
        scorer = load_scorer(found, args.task, model_for=args.run)[0] if found is not None else None
        result = evaluate_lattice(load_model(args.run, args.device), args.data, args.task, args.episodes,
                                  args.frames, tuple(args.policies) if explicit else None, args.seed, args.bootstrap,
                                  args.reference, progress=not args.quiet, scorer=scorer)  # fmt: skip
    elif args.task != "census":
        where = (f"{args.data} is seen from the {rig} rig, where the task is census" if rig
                 else f"{args.data} is not a part (no manifest.json)")  # fmt: skip
        raise ConfigError(f"--task {args.task}: needs one lattice part (generate --split cluttered); {where}")
    else:
        result = _evaluate_ring(args)
    run = Path(args.run)
    bundled = not run.exists() and bundled_path(str(args.run)).is_dir()
    out = args.out or (Path("runs") / str(args.run) / "eval-active" if bundled else run / "eval-active")
    if rig == "lattice":
        from activescene.evaluate.lattice import write_lattice_report

        paths = write_lattice_report(result, args.out or out.parent / f"eval-{result['task']}")
    else:
        paths = write_active_report(result, out)
    print(paths["md"].read_text())
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0


def _part_rig(data: Path | str) -> str | None:
    """The camera rig of a part, from its manifest's config (``ring`` where it says nothing); None where ``data``
    is no readable part (the reader then says what is wrong)."""
    try:
        manifest = json.loads((Path(data) / "manifest.json").read_text())
    except (OSError, ValueError):
        return None
    try:
        return manifest["config"]["scene"]["camera"].get("rig", "ring")
    except (KeyError, TypeError, AttributeError):
        return "ring"


def _evaluate_ring(args: argparse.Namespace) -> dict:
    from activescene.evaluate.active import DEFAULT_POLICIES, evaluate_active
    from activescene.protocol import EPISODE_FRAMES

    explicit = args.policies is not None
    return evaluate_active(args.run, args.data, args.episodes, args.frames or EPISODE_FRAMES,
                             tuple(args.policies) if explicit else DEFAULT_POLICIES, args.seed, args.batch_size,
                             args.bootstrap, args.device, args.workers, args.allow_incomplete,
                             args.reference or "greedy", explicit=explicit, progress=not args.quiet,
                             require_reference=args.reference is not None)  # fmt: skip


def cmd_gate(args: argparse.Namespace) -> int:
    from activescene.active.tasks import Recognition
    from activescene.evaluate.gate import gate, gate_lines, write_gate
    from activescene.locks import make_folder

    out = args.out or Path("runs") / "gate"
    make_folder(out, create=False)  # before the episodes: a bad --out fails at once
    recognition = Recognition(min_pixels=args.min_pixels, hollow_axis_deg=args.hollow_axis_deg)
    result = gate(args.data, args.task, args.episodes, args.frames, recognition, args.seed, progress=not args.quiet)
    paths = write_gate(result, out)
    print("\n".join(gate_lines(result)))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0 if result["passed"] else 1


def cmd_train_greedy(args: argparse.Namespace) -> int:
    from activescene.active.greedy import GreedyConfig, check_parts, file_stem, find_scorer, train_greedy
    from activescene.active.tasks import DEFAULT_FRAMES, Recognition
    from activescene.locks import file_lock, make_folder
    from activescene.models.io import bundled_path
    from activescene.query import load_model

    if args.out is None and not Path(args.model).is_dir() and bundled_path(str(args.model)).is_dir():
        raise ConfigError(f"{args.model} is a bundled model; pass --out FOLDER for its {args.task} policy")
    config = GreedyConfig(rounds=args.rounds, episodes=args.episodes, scenes=args.scenes,
                          val_episodes=args.val_episodes, seed=args.seed, task=args.task,
                          frames=DEFAULT_FRAMES[args.task])  # fmt: skip
    stem = file_stem(args.task)
    model = load_model(args.model, args.device)  # the model and both parts checked before any folder is made
    check_parts(model, args.data, args.val)
    out = make_folder(args.out or args.model)
    busy = f"train-greedy: another train-greedy is writing into {out} ({{holder}}); wait for it"
    with file_lock(out / f".{stem}.lock", busy):
        record = train_greedy(model, args.data, args.val, out, config, Recognition(), progress=not args.quiet)
    for r in record["rounds"]:
        mark = " (chosen)" if r["round"] == record["chosen_round"] else ""
        what = "success" if args.task == "seek" else "recall"
        print(f"round {r['round']}: {r['states']} states, val {what} after {config.frames} frames "
              f"{r['val_success']:.3f}{mark}")  # fmt: skip
    found = find_scorer(args.model, args.task)
    if found is not None and found.resolve() == out.resolve():
        hint = f"evaluate-active {args.model} --task {args.task} runs it as greedy"
    else:
        hint = f"to run it as greedy, copy both files beside the model it was trained for ({args.model})"
    print(f"wrote {out / (stem + '.safetensors')} and {out / (stem + '.json')} (TensorBoard: {out / stem / 'tb'}); "
          f"{hint}")  # fmt: skip
    return 0


def cmd_search_plan(args: argparse.Namespace) -> int:
    from activescene.active.planning import search_plan, write_plan
    from activescene.models.io import PLAN_FILE, bundled_path, load

    if not Path(args.run).exists() and bundled_path(str(args.run)).is_dir() and args.out is None:
        raise ConfigError(f"{args.run} is a bundled model; pass --out FILE for its plan")
    target = Path(args.out or Path(args.run) / PLAN_FILE)
    if target.is_dir():  # before the search: a bad --out fails at once
        raise ConfigError(f"--out {target}: is a folder; name the plan's .json file")
    if target.suffix.lower() != ".json":
        raise ConfigError(f"--out {target}: name a .json file for the plan")
    if target.is_file():  # a plan is replaced by a new one; anything else is someone's file
        import json

        try:
            old = json.loads(target.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            old = None
        if not (isinstance(old, dict) and "moves" in old):
            raise ConfigError(f"--out {target}: exists and is not a plan; choose another file")
    if args.out:
        from activescene.locks import make_folder

        make_folder(Path(args.out).parent, create=False)
    model = load(args.run, args.device).model
    result = search_plan(model, args.data, args.episodes, args.frames, args.beam, args.seed, device=args.device,
                         progress=not args.quiet)  # fmt: skip
    path = write_plan(result, target)
    moves = " ".join(f"{m:+d}" for m in result["moves"])
    print(f"best open-loop plan on {args.data} ({args.episodes} episodes): {moves}")
    print("success after each frame: " + " ".join(f"{m:.3f}" for m in result["mean"]))
    print(f"wrote {path}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors: ``activescene VERB: error: ...`` and where to look, without
    the usage block (``--help`` still prints it)."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="activescene",
        description="Active scene understanding: RGB-D scene datasets, networks, training, evaluation.",
    )
    parser.add_argument("--version", action="version", version=f"activescene {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("generate", help="render one split/part of a dataset into tar shards (resumable)")
    _add_dataset_options(p)
    p.add_argument("--split", required=True, choices=list(SPLITS),
                   help="the kind of scene: clear (objects alone), occluded (a wall slab among them) or cluttered "
                   "(occluders among objects spread over the room, seen from the lattice rig; docs/world.md)",
                   )  # fmt: skip
    p.add_argument(
        "--part",
        required=True,
        choices=list(PARTS),
        help="the role of the scenes: train, val (validation: curves, choices, sweeps) or test (the final tables only)",
    )
    p.add_argument("--scenes", required=True, type=positive_int, help="number of scenes in this split/part")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("generate-suite", help="both splits: train, val and test (the thesis: 20,000 and 1,000 test)")
    _add_dataset_options(p)
    p.add_argument("--train", type=count_int, default=20000, help="training scenes per split (default 20000)")
    p.add_argument("--val", type=count_int, default=500, help="validation scenes per split (default 500)")
    p.add_argument("--test", type=count_int, default=1000, help="test scenes per split (default 1000)")
    p.set_defaults(func=cmd_generate_suite)

    p = sub.add_parser("verify", help="re-read every shard; check checksums, schema and arrays")
    p.add_argument("path", type=path_arg, help="dataset folder or one shard")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser("show", help="contact sheet of one scene (RGB, depth, mask, top-down map)")
    p.add_argument("path", type=path_arg, help="dataset folder or one shard")
    p.add_argument("--scene", type=nonempty, help="scene id, e.g. occluded-train-000003 (default: the first)")
    p.add_argument("--out", type=path_arg, help="PNG to write (default: SCENE_ID.png)")
    p.add_argument("--rerun", type=path_arg, help="write a 3D Rerun recording (.rrd) of the scene (the viz extra); the "
                   "contact sheet too only with --out")  # fmt: skip
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("train", help="train a scene-understanding model (CPU, GPU or torchrun)")
    p.add_argument("--config", type=path_arg, help="YAML/JSON run config (model and train sections)")
    p.add_argument("--out", type=path_arg, default=Path("runs/train"), help="run folder (default runs/train)")
    p.add_argument("--resume", type=path_arg, help="continue the run in this folder exactly where it stopped")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--stop-at",
        type=positive_int,
        help="stop after this many updates (with a checkpoint) while the schedule follows train.updates: "
        "a time slice of a longer run, continued with --resume",
    )
    p.add_argument("--print-config", action="store_true",
                   help="print every field of the run config in effect (file and overrides), with its default and "
                   "doc, and exit without training")  # fmt: skip
    p.add_argument("overrides", nargs="*", help="key=value overrides, e.g. train.updates=100 model.encoder=cnn")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="docs/evaluation.md metrics with 95%% intervals; thesis-style tables")
    p.add_argument(
        "runs",
        nargs="+",
        type=path_arg,
        help="run folder(s) made by train, model folders or bundled names (cpu-small); a folder also gets its own "
        "tables in FOLDER/eval",
    )
    p.add_argument("--data", type=path_arg, help="dataset root with SPLIT/PART, or one test or val folder")
    p.add_argument("--combine", action="store_true", help="join the runs' own eval/metrics.json into --out, "
                   "reading no data (runs evaluated at different times)")  # fmt: skip
    p.add_argument("--paired", action="store_true", help="two runs A B on the same clips of one --data part: "
                   "A minus B per stream with a paired 95%% interval")  # fmt: skip
    p.add_argument("--against", type=path_arg, help="another rendering of the --data part's scenes (the same "
                   "--seed and scene settings, another --renderer): each run on --data minus on it, per stream, "
                   "paired per scene (the renderer gap)")  # fmt: skip
    p.add_argument(
        "--part",
        choices=["test", "val"],
        help="test (the final tables, default) or val (for choices and sweeps), under a dataset root",
    )
    p.add_argument("--allow-incomplete", action="store_true", help="evaluate a part whose generation is unfinished")
    p.add_argument("--out", type=path_arg, help="also write the combined metrics.json and tables.md here")
    p.add_argument("--batch-size", type=positive_int, default=32)
    p.add_argument("--bootstrap", type=positive_int, default=1000, help="bootstrap resamples (default 1000)")
    p.add_argument("--seed", type=count_int, default=0, help="seed of the evaluation clips and the bootstrap")
    p.add_argument("--workers", type=count_int, default=0, help="data-loader workers")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--max-scenes", type=positive_int, help="only the first N scenes of each part")
    p.add_argument("--sensor-noise", default="none", metavar="MODEL",
                   help="see the frames through a depth camera's errors: none (default), kinect, or kinect@LEVEL "
                   "(e.g. kinect@2, twice the noise; docs/world.md); the tables go to RUN/eval-MODEL")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("evaluate-active", help="active vs. passive vision: success rate per frame and policy")
    p.add_argument("run", type=path_arg, help="run folder or bundled model (on the ring, one with a Q stream runs "
                   "the greedy policy)")  # fmt: skip
    p.add_argument(
        "--data", required=True, type=path_arg, help="a test (or val) part, e.g. data/cpu-small/occluded/test"
    )
    p.add_argument("--allow-incomplete", action="store_true", help="evaluate a part whose generation is unfinished")
    p.add_argument("--out", type=path_arg, help="output folder (default RUN/eval-active; on a lattice part "
                   "RUN/eval-seek or RUN/eval-census)")  # fmt: skip
    p.add_argument("--task", choices=["census", "seek"], default="census",
                   help="census (list the room; the ring's task, the default) or seek (find a queried object; a "
                   "lattice part, docs/active.md)")  # fmt: skip
    p.add_argument("--episodes", type=positive_int, default=500, help="episodes (default 500)")
    p.add_argument("--frames", type=positive_int, help="frames per episode (default: the ring 14; lattice seek 4, "
                   "census 3)")  # fmt: skip
    p.add_argument(
        "--policies",
        nargs="+",
        help="ring, default: greedy open-loop nbv-entropy nbv-coverage static+5 static+2 static+1 random oracle "
        "(those the model can run); also plan:M1,M2,... and oracle-loss. Lattice: greedy (where the model carries "
        "a policy of the task, train-greedy) random frontier info-gain query oracle-reader and plan:forward,left,... "
        "(docs/active.md)",
    )
    p.add_argument(
        "--reference",
        help="the policy every other is compared with, paired (default greedy, when the model has "
        "it; on a lattice part info-gain)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--batch-size", type=positive_int, default=50, help="ring: episodes run at once (default 50)")
    p.add_argument("--bootstrap", type=positive_int, default=1000, help="bootstrap resamples of every interval "
                   "(default 1000)")  # fmt: skip
    p.add_argument("--seed", type=count_int, default=0, help="seed of the episodes (default 0; the same seed and "
                   "count give the same episodes)")  # fmt: skip
    p.add_argument("--workers", type=count_int, default=0, help="ring: data-loading workers (default 0)")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.set_defaults(func=cmd_evaluate_active)

    from activescene.active.greedy_config import GreedyConfig
    from activescene.active.tasks import Recognition

    GREEDY_DEFAULTS = GreedyConfig()
    p = sub.add_parser("gate", help="before any training: does the choice of view matter on a lattice part? "
                       "(oracle, open-loop plan and baselines by a perfect reader; exit 1 when it fails; "
                       "docs/active.md)")  # fmt: skip
    p.add_argument("--data", required=True, type=path_arg, help="a lattice part, e.g. data/cluttered/cluttered/val")
    p.add_argument("--task", required=True, choices=["seek", "census"])
    p.add_argument("--episodes", type=positive_int, default=2000, help="episodes (default 2000)")
    p.add_argument("--frames", type=positive_int, help="frames per episode (default: seek 4, census 3; at most 8)")
    p.add_argument(
        "--min-pixels",
        type=positive_int,
        default=Recognition.min_pixels,
        help=f"pixels an object needs in a view to be recognised (default {Recognition.min_pixels})",
    )
    p.add_argument("--hollow-axis-deg", type=float, default=Recognition.hollow_axis_deg,
                   help="a hollow cube is recognised only from within this angle of its open axis "
                   f"(default {Recognition.hollow_axis_deg:g})")  # fmt: skip
    p.add_argument("--seed", type=count_int, default=0, help="seed of the episodes (default 0)")
    p.add_argument("--out", type=path_arg, help="output folder (default runs/gate): gate-TASK.json, .md and .png")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_gate)

    p = sub.add_parser("train-greedy", help="learn where to look on a lattice part, for seek or census (the greedy "
                       "view scorer, DAgger on a frozen scene model; resumable; docs/active.md)")  # fmt: skip
    p.add_argument("model", type=path_arg, help="the scene model: a run folder (the policy is written into it), a "
                   "model folder or a bundled model's name (then --out)")  # fmt: skip
    p.add_argument("--data", required=True, type=path_arg, help="a lattice train part, e.g. "
                   "data/cluttered/cluttered/train")  # fmt: skip
    p.add_argument("--val", required=True, type=path_arg, help="a lattice val part (chooses the round)")
    p.add_argument("--task", choices=["seek", "census"], default="seek", help="seek (default; 4 frames) or census "
                   "(3 frames)")  # fmt: skip
    p.add_argument("--out", type=path_arg, help="folder of the policy (default the model's run folder)")
    p.add_argument("--rounds", type=positive_int, default=GREEDY_DEFAULTS.rounds, help="DAgger rounds (default "
                   f"{GREEDY_DEFAULTS.rounds})")  # fmt: skip
    p.add_argument("--episodes", type=positive_int, default=GREEDY_DEFAULTS.episodes,
                   help=f"episodes per round (default {GREEDY_DEFAULTS.episodes})")  # fmt: skip
    p.add_argument("--scenes", type=positive_int, default=GREEDY_DEFAULTS.scenes,
                   help=f"train scenes read (default {GREEDY_DEFAULTS.scenes})")  # fmt: skip
    p.add_argument("--val-episodes", type=positive_int, default=GREEDY_DEFAULTS.val_episodes,
                   help=f"val episodes scoring each round (default {GREEDY_DEFAULTS.val_episodes})")  # fmt: skip
    p.add_argument("--seed", type=count_int, default=0, help="seed of the episodes, exploration and weights "
                   "(default 0)")  # fmt: skip
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_train_greedy)

    p = sub.add_parser("search-plan", help="the best fixed sequence of moves on a val part (an open-loop baseline)")
    p.add_argument("run", type=path_arg, help="run folder or model (its plan goes to RUN/plan.json)")
    p.add_argument("--data", required=True, type=path_arg, help="a val part, e.g. data/cpu-small/occluded/val")
    p.add_argument("--out", type=path_arg, help="the plan's JSON (default RUN/plan.json, read by evaluate-active)")
    p.add_argument("--episodes", type=positive_int, default=300)
    p.add_argument("--frames", type=positive_int, default=14)
    p.add_argument("--beam", type=positive_int, default=8, help="prefixes kept at each step (default 8)")
    p.add_argument("--seed", type=count_int, default=0, help="seed of the episodes (default 0)")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_search_plan)

    p = sub.add_parser("demo", help="a fresh scene, a trained model watching it, one picture of what it answers")
    p.add_argument("--model", default="cpu-small", help="a bundled model (default cpu-small) or a run folder")
    p.add_argument("--out", type=path_arg, default=Path("runs/demo"), help="folder for demo.png (default runs/demo)")
    p.add_argument("--seed", type=count_int, help="the scene's seed (default: a fresh one)")
    p.add_argument("--rerun", type=path_arg, help="also write a 3D Rerun recording (.rrd): frames, depth in the room, "
                   "true and estimated camera, the model's map and listing (the viz extra)")  # fmt: skip
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("few-shot", help="learn a new question from a few scenes on the frozen embedding")
    p.add_argument(
        "task",
        help="contains-COLOUR, contains-SHAPE, count-objects, any-stacked, count-stacked, or "
        "MODULE:NAME for a task of your own (a Task, or a function scene JSON -> label)",
    )
    p.add_argument("--classes", type=positive_int, default=2, help="labels of a MODULE:FUNCTION task (default 2)")
    p.add_argument("--save", type=path_arg, help="keep the learned head in this folder (activescene.load_head)")
    p.add_argument("--model", default="cpu-small", help="a bundled model (default cpu-small) or a run folder")
    p.add_argument(
        "--data", type=path_arg, default=Path("data/cpu-small"), help="dataset root (SPLIT/train, SPLIT/test)"
    )
    p.add_argument("--split", default="occluded", help="clear or occluded (default)")
    p.add_argument("--train-scenes", type=positive_int, default=200)
    p.add_argument("--test-scenes", type=positive_int, default=100)
    p.add_argument("--steps", type=positive_int, default=3000, help="updates of the new head (the thesis: 3,000)")
    p.add_argument("--head", default="slots", help="slots (default: a linear layer on what enumerate lists), "
                   "program (a one-line program over the listing, picked: for few labels) or cells (the decoded map, "
                   "or the vector embedding); docs/query.md")  # fmt: skip
    p.add_argument("--test-part", default="test", help="the part scored: test (default) or val, where heads "
                   "and settings are chosen")  # fmt: skip
    p.add_argument(
        "--baseline-steps",
        type=count_int,
        default=0,
        help="also train a fresh encoder and the head from raw frames for this many updates",
    )
    p.add_argument("--seed", type=count_int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", type=path_arg, help="write TASK.json and TASK.md here")
    p.set_defaults(func=cmd_few_shot)

    p = sub.add_parser("calibrate", help="choose a trained model's listing threshold on a val part (--write keeps it)")
    p.add_argument("model", help="a run folder, a model folder or a bundled model's name")
    p.add_argument("--data", required=True, type=path_arg, nargs="+", help="val parts, pooled (never a test part)")
    p.add_argument("--max-scenes", type=positive_int, help="only the first N scenes")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--write", action="store_true", help="store the best threshold in the model's model.json")
    p.add_argument("--force", action="store_true", help="with --write, also into a model bundled with the package")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("bundle", help="ship a trained run's weights inside the package, as a named model")
    p.add_argument("run", type=path_arg, help="run folder (its newest complete checkpoint)")
    p.add_argument("--name", default="cpu-small", help="the bundled model's name (default cpu-small)")
    p.add_argument("--evaluation", type=path_arg, help="tables.md to ship beside it (default RUN/eval/tables.md)")
    p.add_argument("--command", dest="train_command", help="how the run was trained, recorded in provenance.json")
    p.add_argument("--force", action="store_true", help="replace a bundled model of that name (the shipped ones too)")
    p.set_defaults(func=cmd_bundle)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args, extra = build_parser().parse_known_args(argv)
    except SystemExit as exc:  # argparse: --help, --version, or a bad argument (its one error line printed)
        return exc.code if isinstance(exc.code, int) else 2
    if extra and args.command == "train":  # key=value overrides on both sides of an option are still overrides
        args.overrides = [*args.overrides, *(e for e in extra if "=" in e and not e.startswith("-"))]
        extra = [e for e in extra if not ("=" in e and not e.startswith("-"))]
    if extra:
        print(f"activescene {args.command}: error: unrecognized arguments: {' '.join(extra)} "
              f"(see activescene {args.command} --help)", file=sys.stderr)  # fmt: skip
        return 2
    try:
        return args.func(args)
    except ActivesceneError as exc:  # the project's own input errors; anything else is a bug: its traceback shows
        print(f"activescene {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"activescene {args.command}: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except OSError as exc:  # the disk, not the input: one line, and what the user can do about it
        reason = WRITE_FAULTS.get(exc.errno)
        if reason is None:
            raise
        where = f" writing {exc.filename}" if exc.filename else ""
        print(f"activescene {args.command}: error: {reason}{where}; every file finished before it is kept "
              "(each is written whole, then renamed), so fix that and rerun the same command to resume",
              file=sys.stderr)  # fmt: skip
        return 2


WRITE_FAULTS = {
    errno.ENOSPC: "disk full",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
}
"""OS errors that mean "cannot write here", turned into one line by ``main``."""


if __name__ == "__main__":
    raise SystemExit(main())
