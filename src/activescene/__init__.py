"""activescene: active scene understanding from RGB-D image sequences.

Stages, in the order the data flows: ``scene`` (what a scene is and how one is
sampled), ``render`` (renderer protocol and backends), ``data`` (shards on
disk, clips), ``models`` (encoders and streams), ``train``, ``active``
(where to look next), ``evaluate``, and ``query`` (questions to a trained
model). ``load_model`` is the front door to the last: importing the package
stays light, torch loads only when a model does.
"""

from activescene.version import __version__

__all__ = ["__version__", "few_shot", "load_head", "load_model"]


def load_model(name_or_run, device: str = "cpu"):
    """A trained model to ask about scenes: a bundled one by name (``"cpu-small"``), a run or a model folder
    (``activescene.query.load_model``; the network alone: ``activescene.models.io.load``)."""
    from activescene.query import load_model as load

    return load(name_or_run, device)


def few_shot(model, task, train, test, **options):
    """Learn a new question from a few labelled scenes on a model's frozen embedding; returns the head
    (``activescene.fewshot.few_shot``: ``head.result``, ``head.save``, ``Scene.ask(head)``). ``model``: what
    ``load_model`` returns, or a bundled model's name or a run folder."""
    from activescene.fewshot import few_shot as learn

    if isinstance(model, str) or hasattr(model, "__fspath__"):
        model = load_model(model)
    return learn(model, task, train, test, **options)


def load_head(folder, model, task=None):
    """A few-shot head kept with ``head.save(folder)``, for ``model`` (``activescene.fewshot.load_head``)."""
    from activescene.fewshot import load_head as load

    if isinstance(model, str) or hasattr(model, "__fspath__"):
        model = load_model(model)
    return load(folder, model, task)


__all__ = ["__version__", "few_shot", "load_head", "load_model"]
