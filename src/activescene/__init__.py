"""activescene: active scene understanding from RGB-D image sequences.

Stages, in the order the data flows: ``scene`` (what a scene is and how one is
sampled), ``render`` (renderer protocol and backends), ``data`` (shards on
disk). Each stage imports only from the stages before it.
"""

__version__ = "0.1.0"
