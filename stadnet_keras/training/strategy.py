"""The ``tf.distribute`` strategy of a training run, its chief, fits on N replicas equal to one process's.

Also: a lost worker as one line (:class:`PeerLostError`).

``training.strategy``: ``default`` (no distribution), ``mirrored``
(``tf.distribute.MirroredStrategy``, all local GPUs, also runs on one CPU) or
``multi_worker`` (``tf.distribute.MultiWorkerMirroredStrategy``, cluster from
``TF_CONFIG``). Only the chief (:func:`is_chief`) writes the run directory.

:func:`replica_consistent_fit` holds a ``fit`` on N replicas to the steps one process
takes on the same global batch. ``tf.data``'s ``DATA`` auto-shard splits every batch of
the reader in order (every worker reads the whole stream and keeps its slice: worker
``i`` the ``i``-th), so a sample is seen once per step, in the single process's order;
Keras' loss reduction (each replica's mean, scaled by ``1/N``, gradients summed) gives
the global batch's mean when the slices are equal. What would still differ:

- BatchNormalization normalises with its replica's slice statistics: it runs
  ``synchronized`` (the global batch's mean and variance, all-reduced sums);
- Dropout draws, on every replica, the mask of its slice from the same seed (the
  replicas share one mask, none equals the single process's): each replica draws the
  mask of the whole global batch (one all-gather of the slice sizes, then the single
  process's draw) and keeps its own rows;
- Keras 3.15's symbolic build, under any strategy, draws one batch from the dataset
  before the epoch: one more pass of the reader's generator, so the epoch is shuffled
  in the next epoch's order. The build is given the dataset's element spec instead;
- Keras 3.15 ``fit`` under ``MultiWorkerMirroredStrategy`` fails before the first step:
  that first batch is all-reduced as one tensor, which a dict of inputs cannot be
  (keras-team/keras#20329), and the per-step logs are reduced with
  ``reduce("MEAN", axis=0)``, which a scalar cannot be (keras-team/keras#20585,
  tensorflow/tensorflow#72388): scalar step outputs are given a length-1 axis. The epoch
  logs that callbacks see are Keras' metric results read across the replicas (every
  replica's totals and counts summed): the global values.

The last, partial batch of an epoch is split unevenly (``tf.data`` fills the first
slices first) and Keras averages the per-replica means, so that one step weights its
samples differently from a single process; the logged metrics stay exact. A training
split that is a multiple of the batch size (or ``steps_per_epoch``: full batches from a
repeating stream) has no partial batch.

A lost worker. A killed worker's connections are reset, or its heartbeats to
TensorFlow's coordination service stop (about 10 s), and the survivor's next collective
op fails with ``Unavailable``. A worker that is alive but stuck (a hung file system, a
deadlock) keeps sending heartbeats, and collective ops wait for it for ever by default:
:func:`make_strategy` gives them ``timeout_seconds`` (``training.peer_timeout``), after
which the step fails with ``DeadlineExceeded``. :func:`peer_failure` turns either into a
:class:`PeerLostError` of one line naming the lost worker and the committed epochs.
"""

from __future__ import annotations

import contextlib
import re

def make_strategy(name: str = "default", peer_timeout: float | None = None):
    """The `tf.distribute` strategy named by `training.strategy`.

    Args:
        name: `default`, `mirrored` or `multi_worker`.
        peer_timeout: seconds a `multi_worker` collective op waits for the other workers
            before it fails (`training.peer_timeout`; None: for ever, TensorFlow's default).
    """
    import tensorflow as tf

    if name == "default":
        return tf.distribute.get_strategy()
    if name == "mirrored":
        return tf.distribute.MirroredStrategy()
    if name == "multi_worker":
        options = tf.distribute.experimental.CommunicationOptions(
            timeout_seconds=None if peer_timeout is None else float(peer_timeout))
        return tf.distribute.MultiWorkerMirroredStrategy(communication_options=options)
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


class PeerLostError(RuntimeError):
    """A worker of a multi-worker run was lost (killed, stopped, unreachable, or slower than
    ``training.peer_timeout``); ``stadnet train`` prints it as one line and exits 3."""


_TASK = re.compile(r"/job:(\w+)/replica:\d+/task:(\d+)")
_REASONS = (
    ("Connection reset by peer", "its connection was reset"),
    ("stopped sending heartbeats", "it stopped sending heartbeats"),
    ("timed out", "a collective step timed out"),
    ("failed to connect", "it cannot be reached"),
    ("Socket closed", "its connection was closed"),
)


def peer_failure(error, strategy, run_dir, committed, peer_timeout=None) -> PeerLostError | None:
    """The :class:`PeerLostError` a collective op's failure means, or None for any other error.

    Args:
        error: the exception raised by `fit` (or by a metric read between steps).
        strategy: the run's strategy; only a multi-worker one loses peers.
        run_dir: the run directory (named in the message).
        committed: epochs committed in the run directory (resumable), or a callable returning
            them (called only for a lost peer).
        peer_timeout: `training.peer_timeout` (named when the step timed out).

    Example:
    ```python
    try:
        model.fit(...)
    except Exception as error:
        lost = peer_failure(error, strategy, "runs/x", committed=3)
        if lost is None:
            raise
        raise lost from error
    ```
    """
    import tensorflow as tf

    lost_kinds = (tf.errors.UnavailableError, tf.errors.DeadlineExceededError, tf.errors.AbortedError,
                  tf.errors.CancelledError)
    if not isinstance(error, lost_kinds) or not _is_multi_worker(strategy):
        return None
    committed = int(committed() if callable(committed) else committed)
    message = str(getattr(error, "message", error))
    resolver = strategy.cluster_resolver
    own = (str(resolver.task_type), str(resolver.task_id))
    peers = sorted({f"/job:{job}/task:{task}" for job, task in _TASK.findall(message) if (job, task) != own})
    reason = next((text for marker, text in _REASONS if marker.lower() in message.lower()), None)
    if isinstance(error, tf.errors.DeadlineExceededError) or reason == "a collective step timed out":
        what = (f"a collective step waited training.peer_timeout={peer_timeout:g} s for the other workers"
                if peer_timeout is not None else "a collective step timed out waiting for the other workers")
    else:
        what = f"worker {', '.join(peers) or 'of the cluster'} is lost" + (f" ({reason})" if reason else "")
    if committed > 0:
        then = f"epochs 0-{committed - 1} are committed: start every worker again with --resume"
    else:
        then = "no epoch was committed: start every worker again"
    return PeerLostError(f"{run_dir}: multi-worker training stopped: {what}; {then}. "
                         f"Received: {type(error).__name__} on /job:{own[0]}/task:{own[1]}")


def _is_multi_worker(strategy) -> bool:
    extended = getattr(strategy, "extended", None)
    return bool(getattr(extended, "_in_multi_worker_mode", lambda: False)())


def _global_batch_dropout(layer):
    """`layer.call` that drops out the replica's rows of the whole global batch's mask."""
    import tensorflow as tf

    original = type(layer).call.__get__(layer)

    def call(inputs, training=False):
        context = tf.distribute.get_replica_context()
        if not training or not layer.rate or context is None or context.num_replicas_in_sync == 1:
            return original(inputs, training=training)
        local = tf.shape(inputs)[:1]
        sizes = context.all_gather(local, axis=0)  # every replica's slice, in replica (= batch) order
        offset = tf.reduce_sum(sizes[: context.replica_id_in_sync_group])
        after = tf.reduce_sum(sizes) - offset - local[0]
        padding = tf.concat([[[offset, after]], tf.zeros([len(inputs.shape) - 1, 2], tf.int32)], axis=0)
        dropped = original(tf.pad(inputs, padding), training=True)  # the single process's draw
        return dropped[offset : offset + local[0]]

    return call


def _with_length_axis(step):
    """A train/test step whose scalar outputs have shape (1,) (Keras' multi-worker log reduction)."""
    import tensorflow as tf
    from keras import tree

    def wrapped(data):
        return tree.map_structure(lambda value: tf.reshape(value, [1]) if value.shape.rank == 0 else value, step(data))

    return wrapped


@contextlib.contextmanager
def replica_consistent_fit(model, strategy):
    """Inside the block, `model.fit` on the strategy's replicas takes the single process's steps (module docs).

    A model built outside any strategy's scope is left alone. Otherwise Keras' symbolic
    build reads the dataset's element spec; with several replicas every
    BatchNormalization layer runs `synchronized` and every Dropout layer draws the
    global batch's mask; with several workers the step outputs get their length-1 axis.
    All of it is undone afterwards (the saved layers keep their configuration).

    Args:
        model: a compiled Keras model, built in `strategy.scope()`.
        strategy: its `tf.distribute` strategy (or None).

    Example:
    ```python
    with strategy.scope():
        head = build_stadnet_head(5, sequence_length=4, embedding_dim=16)
        compile_for_fit(head, make_optimizer(), "sparse_categorical_crossentropy", ["accuracy"])
    with replica_consistent_fit(head, strategy):
        head.fit(train_dataset, epochs=2)
    ```
    """
    import keras

    if strategy is None or getattr(model, "_distribute_strategy", None) is None:
        yield model  # built outside any strategy: Keras builds lazily, from the first traced step
        return
    replicas = int(strategy.num_replicas_in_sync)
    layers = list(model._flatten_layers()) if replicas > 1 else []
    norms = [layer for layer in layers if isinstance(layer, keras.layers.BatchNormalization)]
    dropouts = [layer for layer in layers if isinstance(layer, keras.layers.Dropout)]
    saved_sync = [layer.synchronized for layer in norms]
    patched = []  # (object, attribute) set on the instance, deleted afterwards
    original_build = type(model)._maybe_symbolic_build.__get__(model)

    def symbolic_build(iterator=None, data_batch=None):
        if iterator is not None and data_batch is None:  # shapes only: no batch is drawn from the data
            data_batch = iterator.data_adapter.get_tf_dataset().element_spec
        return original_build(data_batch=data_batch)

    replacements = [(model, "_maybe_symbolic_build", symbolic_build)]
    replacements += [(layer, "call", _global_batch_dropout(layer)) for layer in dropouts]
    if _is_multi_worker(strategy):
        replacements += [(model, "train_step", _with_length_axis(model.train_step)),
                         (model, "test_step", _with_length_axis(model.test_step))]
    try:
        for layer in norms:
            layer.synchronized = True
        for target, name, value in replacements:
            object.__setattr__(target, name, value)
            patched.append((target, name))
        yield model
    finally:
        for target, name in patched:
            object.__delattr__(target, name)
        for layer, value in zip(norms, saved_sync):
            layer.synchronized = value
