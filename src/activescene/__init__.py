"""activescene: active scene understanding from RGB-D image sequences.

Stages, in the order the data flows: ``scene`` (what a scene is and how one is
sampled), ``render`` (renderer protocol and backends), ``data`` (shards on
disk, clips), ``models`` (encoders and streams), ``train``, ``active``
(where to look next), ``evaluate``, and ``query`` (questions to a trained
model). ``load_model`` is the front door to the last: importing the package
stays light, torch loads only when a model does.
"""

__version__ = "0.1.0"


def load_model(name_or_run, device: str = "cpu", trust_unverified: bool = False):
    """A trained model to ask about scenes: a bundled one by name (``"cpu-small"``) or a run folder
    (``activescene.query.load_model``: devices, and weights without checksums)."""
    from activescene.query import load_model as load

    return load(name_or_run, device, trust_unverified)


__all__ = ["__version__", "load_model"]
