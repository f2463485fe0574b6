"""The protocol's numbers, one home each (no imports: the Gymnasium entry point reads it too).

docs/evaluation.md and docs/active.md describe them; every default that means one of these uses it.
"""

EVAL_FRAMES, EVAL_STRIDE = 18, 2
"""The evaluation clip: 18 frames along +2 views from a seeded start (the thesis's)."""

EPISODE_FRAMES = 14
"""Frames of an active-vision episode: the first view and 13 moves (the thesis's)."""

MAX_EPISODES = 100_000
"""The most episodes one active-vision evaluation (``evaluate-active``, ``gate``) takes."""

MAX_FRAMES = 100
"""The most frames of an episode an active-vision evaluation or plan search (``evaluate-active``,
``search-plan``) runs."""

HISTOGRAM_SPAN = 90.0
"""A per-scene score of K counts (the yaw stream's median, ``evaluate.metrics.histogram_median``) counts errors in
K equal bins over [0, HISTOGRAM_SPAN] degrees: an error modulo a shape's symmetry is at most 90."""
