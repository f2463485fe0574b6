"""The active-vision verbs: ``evaluate-active``, ``gate``, ``train-greedy`` and ``search-plan``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from activescene.cli.args import (
    DEVICE_HELP,
    bootstrap_count,
    count_int,
    device_name,
    int_between,
    path_arg,
    positive_int,
    refuse_inside_inputs,
)
from activescene.errors import ConfigError
from activescene.protocol import MAX_FRAMES


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``evaluate-active``, ``gate``, ``train-greedy``, ``search-plan`` to the parser's sub-commands."""
    p = sub.add_parser("evaluate-active", help="active vs. passive vision: success rate per frame and policy")
    p.add_argument(
        "run",
        type=path_arg,
        help="run folder or bundled model (on the ring, one with a Q stream runs the greedy policy)",
    )
    p.add_argument(
        "--data", required=True, type=path_arg, help="a test (or val) part, e.g. data/cpu-small/occluded/test"
    )
    p.add_argument("--allow-incomplete", action="store_true", help="evaluate a part whose generation is unfinished")
    p.add_argument(
        "--out",
        type=path_arg,
        help="output folder (default RUN/eval-active; on a lattice part RUN/eval-seek or RUN/eval-census; "
        "for a bundled model ./runs/NAME/...)",
    )
    p.add_argument(
        "--task",
        choices=["census", "seek"],
        default="census",
        help="census (list the room; the ring's task, the default) or seek (find a queried object; a "
        "lattice part, docs/active.md)",
    )
    p.add_argument("--episodes", type=positive_int, default=500, help="episodes (default 500)")
    p.add_argument(
        "--frames", type=positive_int, help="frames per episode (default: the ring 14; lattice seek 4, census 3)"
    )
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
    p.add_argument(
        "--bootstrap", type=bootstrap_count, default=1000, help="bootstrap resamples of every interval (default 1000)"
    )
    p.add_argument(
        "--seed",
        type=count_int,
        default=0,
        help="seed of the episodes (default 0; the same seed and count give the same episodes)",
    )
    p.add_argument("--workers", type=count_int, default=0, help="ring: data-loading workers (default 0)")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.set_defaults(func=cmd_evaluate_active)

    from activescene.active.greedy_config import GreedyConfig
    from activescene.active.tasks import Recognition

    GREEDY_DEFAULTS = GreedyConfig()

    p = sub.add_parser(
        "gate",
        help="before any training: does the choice of view matter on a lattice part? "
        "(oracle, open-loop plan and baselines by a perfect reader; exit 1 when it fails; "
        "docs/active.md)",
    )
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
    p.add_argument(
        "--hollow-axis-deg",
        type=float,
        default=Recognition.hollow_axis_deg,
        help="a hollow cube is recognised only from within this angle of its open axis "
        f"(default {Recognition.hollow_axis_deg:g})",
    )
    p.add_argument("--seed", type=count_int, default=0, help="seed of the episodes (default 0)")
    p.add_argument("--out", type=path_arg, help="output folder (default runs/gate): gate-TASK.json, .md and .png")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_gate)

    p = sub.add_parser(
        "train-greedy",
        help="learn where to look on a lattice part, for seek or census (the greedy "
        "view scorer, DAgger on a frozen scene model; resumable; docs/active.md)",
    )
    p.add_argument(
        "model",
        type=path_arg,
        help="the scene model: a run folder (the policy is written into it), a "
        "model folder or a bundled model's name (then --out)",
    )
    p.add_argument(
        "--data", required=True, type=path_arg, help="a lattice train part, e.g. data/cluttered/cluttered/train"
    )
    p.add_argument("--val", required=True, type=path_arg, help="a lattice val part (chooses the round)")
    p.add_argument(
        "--task", choices=["seek", "census"], default="seek", help="seek (default; 4 frames) or census (3 frames)"
    )
    p.add_argument("--out", type=path_arg, help="folder of the policy (default the model's run folder)")
    p.add_argument(
        "--rounds",
        type=positive_int,
        default=GREEDY_DEFAULTS.rounds,
        help=f"DAgger rounds (default {GREEDY_DEFAULTS.rounds})",
    )
    p.add_argument(
        "--episodes",
        type=positive_int,
        default=GREEDY_DEFAULTS.episodes,
        help=f"episodes per round (default {GREEDY_DEFAULTS.episodes})",
    )
    p.add_argument(
        "--scenes",
        type=positive_int,
        default=GREEDY_DEFAULTS.scenes,
        help=f"train scenes read (default {GREEDY_DEFAULTS.scenes})",
    )
    p.add_argument(
        "--val-episodes",
        type=positive_int,
        default=GREEDY_DEFAULTS.val_episodes,
        help=f"val episodes scoring each round (default {GREEDY_DEFAULTS.val_episodes})",
    )
    p.add_argument(
        "--seed", type=count_int, default=0, help="seed of the episodes, exploration and weights (default 0)"
    )
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_train_greedy)

    p = sub.add_parser("search-plan", help="the best fixed sequence of moves on a val part (an open-loop baseline)")
    p.add_argument("run", type=path_arg, help="run folder or model (its plan goes to RUN/plan.json)")
    p.add_argument("--data", required=True, type=path_arg, help="a val part, e.g. data/cpu-small/occluded/val")
    p.add_argument("--out", type=path_arg, help="the plan's JSON (default RUN/plan.json, read by evaluate-active)")
    p.add_argument("--episodes", type=positive_int, default=300)
    p.add_argument(
        "--frames",
        type=int_between(2, MAX_FRAMES),
        default=14,
        help=f"frames per episode, 2 to {MAX_FRAMES} (default 14)",
    )
    p.add_argument("--beam", type=int_between(1, 1000), default=8, help="prefixes kept at each step (default 8)")
    p.add_argument("--seed", type=count_int, default=0, help="seed of the episodes (default 0)")
    p.add_argument("--device", type=device_name, default="cpu", help=DEVICE_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_search_plan)


def cmd_evaluate_active(args: argparse.Namespace) -> int:
    from activescene.evaluate.active_report import REPORT_FILES, write_active_report
    from activescene.locks import make_folder, refuse_folders
    from activescene.models.io import bundled_path

    if args.out:  # before the episodes: a bad --out fails at once, not after them
        make_folder(args.out, create=False)
        refuse_folders(Path(args.out) / f for f in REPORT_FILES)
        refuse_inside_inputs(args.out, data=(args.data,), models=(args.run,))
    explicit = args.policies is not None
    rig = _part_rig(args.data)
    if rig == "lattice":  # seek and census where looking decides (docs/active.md)
        from activescene.active.greedy_store import find_scorer, load_scorer
        from activescene.evaluate.lattice import evaluate_lattice
        from activescene.query import load_model

        wanted = not explicit or "greedy" in args.policies  # a policy file is read only when greedy will run
        found = find_scorer(args.run, args.task) if wanted else None
        scorer = load_scorer(found, args.task, model_for=args.run)[0] if found is not None else None
        result = evaluate_lattice(
            load_model(args.run, args.device),
            args.data,
            args.task,
            args.episodes,
            args.frames,
            tuple(args.policies) if explicit else None,
            args.seed,
            args.bootstrap,
            args.reference,
            progress=not args.quiet,
            scorer=scorer,
        )
    elif args.task != "census":
        where = (
            f"{args.data} is seen from the {rig} rig, where the task is census"
            if rig
            else f"{args.data} is not a part (no manifest.json)"
        )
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
    return evaluate_active(
        args.run,
        args.data,
        args.episodes,
        args.frames or EPISODE_FRAMES,
        tuple(args.policies) if explicit else DEFAULT_POLICIES,
        args.seed,
        args.batch_size,
        args.bootstrap,
        args.device,
        args.workers,
        args.allow_incomplete,
        args.reference or "greedy",
        explicit=explicit,
        progress=not args.quiet,
        require_reference=args.reference is not None,
    )


def cmd_gate(args: argparse.Namespace) -> int:
    from activescene.active.tasks import Recognition
    from activescene.evaluate.gate import gate, gate_lines, write_gate
    from activescene.locks import make_folder

    out = args.out or Path("runs") / "gate"
    make_folder(out, create=False)  # before the episodes: a bad --out fails at once
    refuse_inside_inputs(out, data=(args.data,))
    recognition = Recognition(min_pixels=args.min_pixels, hollow_axis_deg=args.hollow_axis_deg)
    result = gate(args.data, args.task, args.episodes, args.frames, recognition, args.seed, progress=not args.quiet)
    paths = write_gate(result, out)
    print("\n".join(gate_lines(result)))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0 if result["passed"] else 1


def cmd_train_greedy(args: argparse.Namespace) -> int:
    from activescene.active.greedy import file_stem
    from activescene.active.greedy_config import GreedyConfig
    from activescene.active.greedy_store import find_scorer
    from activescene.active.greedy_train import check_parts, train_greedy
    from activescene.active.tasks import DEFAULT_FRAMES, Recognition
    from activescene.locks import file_lock, make_folder
    from activescene.models.io import bundled_path
    from activescene.query import load_model

    if args.out is None and not Path(args.model).is_dir() and bundled_path(str(args.model)).is_dir():
        raise ConfigError(f"{args.model} is a bundled model; pass --out FOLDER for its {args.task} policy")
    config = GreedyConfig(
        rounds=args.rounds,
        episodes=args.episodes,
        scenes=args.scenes,
        val_episodes=args.val_episodes,
        seed=args.seed,
        task=args.task,
        frames=DEFAULT_FRAMES[args.task],
    )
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
        print(
            f"round {r['round']}: {r['states']} states, val {what} after {config.frames} frames "
            f"{r['val_success']:.3f}{mark}"
        )
    found = find_scorer(args.model, args.task)
    if found is not None and found.resolve() == out.resolve():
        hint = f"evaluate-active {args.model} --task {args.task} runs it as greedy"
    else:
        hint = f"to run it as greedy, copy both files beside the model it was trained for ({args.model})"
    print(
        f"wrote {out / (stem + '.safetensors')} and {out / (stem + '.json')} (TensorBoard: {out / stem / 'tb'}); {hint}"
    )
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
    refuse_inside_inputs(target, data=(args.data,))  # the package's bundled models too: their checksums break
    model = load(args.run, args.device).model
    result = search_plan(
        model, args.data, args.episodes, args.frames, args.beam, args.seed, device=args.device, progress=not args.quiet
    )
    path = write_plan(result, target)
    moves = " ".join(f"{m:+d}" for m in result["moves"])
    print(f"best open-loop plan on {args.data} ({args.episodes} episodes): {moves}")
    print("success after each frame: " + " ".join(f"{m:.3f}" for m in result["mean"]))
    print(f"wrote {path}")
    return 0
