"""Probe: how much of the one-step oracle's margin over the +5 sweep is information, and how much is luck.

Along the +5 sweep of ``evaluate-active``'s episodes (val), at each decision up to ``--frames``, every one of
the 7 moves is tried on the pre-rendered views (``activescene.active.rollout.lookahead``) and the listing after
it scored against the truth. Printed per frame:

- ``sweep``: the success after the +5 move; ``oracle``: after the best move (what the ``oracle`` policy takes);
- ``re-look``: after move 0, the view just seen seen again (no new information at all);
- ``oracle at t+-0.1``: the oracle's move chosen at the model's listing threshold t, scored at t - 0.1 and
  t + 0.1, against the sweep's move scored there. A margin that is information survives a small change of
  the threshold; one that is the luck of which listing came out right does not.
- ``soft oracle``: the move with the best success averaged over thresholds t + (-0.2, -0.1, 0, 0.1, 0.2),
  scored at t;
- ``oracle's pick, then +k common views`` against ``sweep, then +k common views``: the oracle's move (or the
  sweep's) is taken, then both paths see the same next ``--after`` views (those the sweep would see two, three,
  ... moves on). A lead that is information about the scene stays once both maps have seen the same new views;
  one that is the luck of the listing after one frame does not;
- how often the oracle takes each move.

    .venv/bin/python scripts/probe_oracle_margin.py runs/cpu-small-active --data data/cpu-small/occluded/val
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from activescene.active.episodes import episode_batches
from activescene.active.rollout import Observations, enumerate_success, lookahead, select_views
from activescene.data.clips import ACTIONS
from activescene.models.io import load

BAND = (-0.2, -0.1, 0.0, 0.1, 0.2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model")
    parser.add_argument("--data", required=True)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=25)
    parser.add_argument("--after", type=int, default=2, help="common views seen after the move")
    args = parser.parse_args()
    model = load(args.model, "cpu").model.eval()
    stream, t0 = model.streams["enumerate"], model.config.list_threshold
    sweep, still = ACTIONS.index(5), ACTIONS.index(0)
    rows: dict[str, list[list[float]]] = {}
    moves: dict[int, list[int]] = {}

    def add(name, frame, values):
        rows.setdefault(name, [[] for _ in range(args.frames + 1)])[frame].extend(values.tolist())

    with torch.no_grad():
        for batch, starts in episode_batches(model, args.data, args.episodes, 0, args.batch_size, torch.device("cpu")):
            B = len(starts)
            obs = Observations(model, batch["frames"])
            state = model.encoder.init_state(B, starts.device)
            views, all_rows = starts, torch.arange(B)
            _, state = model.encoder.integrate(obs.at(all_rows, views), state)
            for frame in range(2, args.frames + 1):
                out = lookahead(model, obs, batch, state, views, losses=False)
                # Every move's listing at every threshold of the band (A moves of B episodes).
                rows_a = all_rows.repeat_interleave(len(ACTIONS))
                target = out.views.reshape(-1)
                current = select_views(batch, rows_a, target)
                pred = stream(model.read(out.embedding.reshape(B * len(ACTIONS), 1, -1)), current)
                at = {
                    d: stream.success_rates(pred, current, threshold=min(max(t0 + d, 0.01), 0.99)).view(B, -1)
                    for d in BAND
                }
                best = at[0.0].argmax(-1)
                soft = torch.stack([at[d] for d in BAND]).mean(0).argmax(-1)
                pick = torch.arange(B)
                moves.setdefault(frame, []).extend(best.tolist())
                add("sweep", frame, at[0.0][:, sweep])
                add("oracle", frame, at[0.0][pick, best])
                add("re-look (move 0)", frame, at[0.0][:, still])
                add("soft oracle", frame, at[0.0][pick, soft])
                for d in (-0.1, 0.1):
                    add(f"sweep at t{d:+.1f}", frame, at[d][:, sweep])
                    add(f"oracle at t{d:+.1f}", frame, at[d][pick, best])
                # Both paths then see the same views, the sweep's own next ones.
                for name, taken in (("oracle's pick", out.views[pick, best]), ("sweep", out.views[:, sweep])):
                    _, path = model.encoder.integrate(obs.at(all_rows, taken), state)
                    for k in range(1, args.after + 1):
                        common = (views + 5 * (k + 1)) % obs.V
                        emb, path = model.encoder.integrate(obs.at(all_rows, common), path)
                        add(
                            f"{name}, then +{k} common",
                            frame,
                            enumerate_success(model, emb, select_views(batch, all_rows, common)),
                        )
                # The episode goes on along the sweep.
                views = (views + 5) % obs.V
                _, state = model.encoder.integrate(obs.at(all_rows, views), state)
    print(f"{args.model} on {args.data}, {args.episodes} episodes along the +5 sweep, listing threshold t = {t0}")
    print("success after the move to frame:  " + "  ".join(f"{f:>5}" for f in range(2, args.frames + 1)))
    for name, per_frame in rows.items():
        print(f"{name:<33}" + "  ".join(f"{np.mean(v):.3f}" for v in per_frame[2:]))
    print("the oracle's move (share of decisions; ties go to the first of -5 -2 -1 0 +1 +2 +5):")
    for frame, picked in moves.items():
        counts = np.bincount(picked, minlength=len(ACTIONS)) / len(picked)
        print(f"  to frame {frame}: " + "  ".join(f"{a:+d} {c:.2f}" for a, c in zip(ACTIONS, counts, strict=True)))


if __name__ == "__main__":
    main()
