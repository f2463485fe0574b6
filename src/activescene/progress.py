"""Progress bars with an ETA for the long verbs (tqdm on stderr), or nothing when progress is off."""

from __future__ import annotations

import sys
from typing import Any


class _Silent:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **kw: Any) -> None:
        pass

    def write(self, line: str) -> None:
        print(line)

    def close(self) -> None:
        pass

    def __enter__(self) -> _Silent:
        return self

    def __exit__(self, *exc: Any) -> None:
        pass


def bar(total: int, desc: str, enabled: bool = True, unit: str = "it"):
    """A tqdm bar of ``total`` ``unit``s (its rate and ETA on stderr), or a silent stand-in with the same
    methods when ``enabled`` is False; use it as a context manager."""
    if not enabled:
        return _Silent()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, smoothing=0.1, dynamic_ncols=True)
