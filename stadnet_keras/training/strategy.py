"""The ``tf.distribute`` strategy of a training run and which worker writes its files.

``training.strategy``: ``default`` (no distribution), ``mirrored``
(``tf.distribute.MirroredStrategy``, all local GPUs, also runs on one CPU) or
``multi_worker`` (``tf.distribute.MultiWorkerMirroredStrategy``, cluster from
``TF_CONFIG``). Only the chief (:func:`is_chief`) writes the run directory.
"""

from __future__ import annotations


def make_strategy(name: str = "default"):
    """The `tf.distribute` strategy named by `training.strategy`."""
    import tensorflow as tf

    if name == "default":
        return tf.distribute.get_strategy()
    if name == "mirrored":
        return tf.distribute.MirroredStrategy()
    if name == "multi_worker":
        return tf.distribute.MultiWorkerMirroredStrategy()
    raise ValueError(f"strategy must be default, mirrored or multi_worker. Received: {name!r}")


def is_chief(strategy) -> bool:
    """True unless this is a non-chief worker of a multi-worker cluster."""
    resolver = getattr(strategy, "cluster_resolver", None)
    if resolver is None:
        return True
    task_type, task_id = getattr(resolver, "task_type", None), getattr(resolver, "task_id", None)
    if task_type in (None, "chief"):
        return True
    if task_type == "worker":
        spec = resolver.cluster_spec().as_dict() if hasattr(resolver, "cluster_spec") else {}
        return "chief" not in spec and int(task_id or 0) == 0
    return False
