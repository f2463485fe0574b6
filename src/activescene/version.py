"""The package version, in one place: the package metadata reads it (``pyproject.toml``), and so does every
record that says which code wrote it (scene JSON, manifests, benchmarks)."""

__version__ = "0.1.0"
