"""``python -m activescene.cli``: the same as ``activescene``."""

from activescene.cli import main

raise SystemExit(main())
