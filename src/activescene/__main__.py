"""``python -m activescene`` runs the command-line interface."""

from activescene.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
