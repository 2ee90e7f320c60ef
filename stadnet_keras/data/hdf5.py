"""Features and embeddings HDF5 files: their format, and the one opener of HDF5 files.

Features file (``stadnet prepare``), ``N`` videos, ``T`` frames (40), crop side ``S``:

=================  ====================  =====  ==========================================
dataset            shape                 dtype  meaning
=================  ====================  =====  ==========================================
``pose``           ``(N, T, 129)``       f4     ``x_dyn`` per frame (raw, not z-scored)
``left``           ``(N, T, S, S, 3)``   u1     left-hand crops (zeros when absent / padding)
``right``          ``(N, T, S, S, 3)``   u1     right-hand crops
``hand_present``   ``(N, T, 2)``         u1     ``[left, right]`` hand found in the frame
``label``          ``(N,)``              i4     0-based class, ``-1`` unknown
``length``         ``(N,)``              i2     original number of frames (before pad / trim)
``video``          ``(N,)``              str    video path relative to the data-set root
``split``          ``(N,)``              str    ``train`` / ``valid`` / ``test`` / …
``fps``            ``(N,)``              f4     frame rate of each video
``static_left``,   ``(N, T)``            i2     optional per-frame static labels (index in
``static_right``                                ``static_class_names``; ``-1`` unknown / padding)
=================  ====================  =====  ==========================================

Embeddings file (``stadnet embed``, written by :func:`embeddings_writer` only):
``left_embedding``, ``right_embedding`` ``(N, T, E)`` f2, ``static_left``,
``static_right`` ``(N, T, n_static)`` f2 (the detector's class probabilities), plus
``pose``, ``label``, ``length``, ``video``, ``split``, ``hand_present``, ``fps`` as
above, and ``static_left_label``, ``static_right_label`` ``(N, T)`` i2 when the features
file has per-frame static labels (indices in ``static_label_class_names``).

Attributes of both: ``kind`` (``"features"`` / ``"embeddings"``), ``format_version``
(:data:`FORMAT_VERSION`), ``fps`` (median over videos), ``T``, ``S``, ``config``
(JSON: how the file was made), ``class_names`` (JSON list, index = label),
``static_class_names`` (JSON list), ``pose_mean``, ``pose_std`` (``(129,)`` f4:
statistics of the valid — non-padding — frames of the ``train`` split; every split when
there is no ``train`` sample, as named by ``pose_stats_split``; a constant feature gets
``std = 1``). Embeddings files add ``embedding_dim``, ``num_static`` and, while
``stadnet embed`` runs, ``done`` / ``complete``.

**Provenance** (:data:`PROVENANCE`): every file states how it was made, so no reader
guesses it from names or folders:

- ``dataset``: ``chalearn`` / ``praxis`` / ``custom`` (which paper table applies);
- ``synthetic``: the videos are the synthetic set of ``stadnet synth``;
- ``split_scheme``: how the ``split`` column was made (``official``: as the source
  lists it; ``paper``: the paper's random re-split);
- ``crop_size``: the hand crop side ``S``; ``layout``: the 97-d layout of ``pose``;
- ``version``: the package version that wrote the file;
- embeddings files also: ``detector`` (the static detector file) and
  ``source_features`` (the features file they were computed from).

A file of an older ``format_version`` (no provenance) is rejected by :func:`check_file`
and :func:`provenance` with a one-line error naming the command that rewrites it.

Per-sample arrays are chunked one sample per chunk (``lzf`` compressed by default), so
reading one video touches one chunk per dataset. Writers write to a temporary file in
the destination folder and rename it when closed without error; a *resumable* writer
(``stadnet embed``) writes ``OUT.partial`` instead, records the samples done, keeps the
partial file when interrupted and continues it when opened again.

**Modules.** Every HDF5 file of the package is opened by :func:`open_hdf5`, here. The
schema, attributes and provenance are :mod:`stadnet_keras.data.hdf5_schema`, the writers
:mod:`stadnet_keras.data.hdf5_writer` (:class:`SampleFileWriter`,
:func:`features_writer`, :func:`embeddings_writer`), the reader and its checks
:mod:`stadnet_keras.data.hdf5_reader` (:class:`SampleFile`, :func:`check_file`,
:func:`read_attributes`, :func:`read_all`). All their public names are importable from
this module, the import path of the file format.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Sequence

from stadnet_keras.data.hdf5_schema import (
    DATASETS, EMBEDDING_DIM, EMBEDDINGS_PROVENANCE, FORMAT_VERSION, POSE_DIM, PROVENANCE, REQUIRED_EMBEDDINGS,
    REQUIRED_FEATURES, WRITTEN_BY, PoseStatistics, base_attributes, check_labels, decode_attributes, embeddings_layout,
    embeddings_schema, encode_attribute, features_schema, provenance, provenance_attributes,
)
from stadnet_keras.exports import lazy_exports
from stadnet_keras.io import partial_path

#: Names of the writer and reader modules, importable from here (they open files through
#: :func:`open_hdf5`, so this module imports them only when a name is first used).
_LAZY = {
    "SampleFileWriter": "stadnet_keras.data.hdf5_writer",
    "embeddings_writer": "stadnet_keras.data.hdf5_writer",
    "features_writer": "stadnet_keras.data.hdf5_writer",
    "SampleFile": "stadnet_keras.data.hdf5_reader",
    "check_file": "stadnet_keras.data.hdf5_reader",
    "read_all": "stadnet_keras.data.hdf5_reader",
    "read_attributes": "stadnet_keras.data.hdf5_reader",
}
__getattr__, _, _LAZY_NAMES = lazy_exports(__name__, _LAZY)
__all__ = [
    "DATASETS", "EMBEDDING_DIM", "EMBEDDINGS_PROVENANCE", "FORMAT_VERSION", "POSE_DIM", "PROVENANCE",
    "REQUIRED_EMBEDDINGS", "REQUIRED_FEATURES", "WRITTEN_BY", "PoseStatistics", "base_attributes", "check_labels",
    "decode_attributes", "embeddings_layout", "embeddings_schema", "encode_attribute", "features_schema",
    "open_hdf5", "partial_path", "provenance", "provenance_attributes", "read_errors",
] + _LAZY_NAMES

#: h5py modes that create a file (the writers, on their temporary file) rather than open an existing one.
_CREATING = ("w", "w-", "x")


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def open_hdf5(path, mode: str = "r", required: Sequence[str] | str = (), what: str = "HDF5 file", *,
              cache_bytes: int | None = None, cache_slots: int | None = None, locking=None):
    """Open an HDF5 file: the one place the package opens one (readers, writers, checks).

    Opening an existing file (``"r"``, ``"r+"``): a missing path, a file that is not
    HDF5, a truncated or corrupt one, one another process holds (HDF5's file lock) and
    (with ``required``) one that lacks a dataset become one-line ``ValueError`` naming
    the file, instead of h5py's ``OSError`` / ``KeyError`` tracebacks. Creating one
    (``"w"``: the writers, on their temporary file) passes the operating system's
    ``OSError`` on (no space left, a read-only folder).

    Args:
        path: the file.
        mode: h5py mode: ``"r"`` (default), ``"r+"`` or ``"w"``.
        required: dataset names the file must hold, or ``"schema"``: those of its
            ``kind`` (:data:`REQUIRED_FEATURES` / :data:`REQUIRED_EMBEDDINGS`).
        what: what the file should be, for the messages (``"features file"``).
        cache_bytes: the chunk cache of each dataset (h5py's ``rdcc_nbytes``; default 1 MiB).
        cache_slots: the slots of that cache (h5py's ``rdcc_nslots``, a prime well above
            the chunks it holds).
        locking: HDF5 file locking (h5py's ``locking``: ``True``, ``False`` or
            ``"best-effort"``; default: HDF5's, on unless ``HDF5_USE_FILE_LOCKING`` says otherwise).

    Returns:
        The open ``h5py.File`` (close it, or use it in a ``with`` block).

    Raises:
        ValueError: ``{path}: ... is not a readable HDF5 file (truncated or corrupt?) ...
            Received: {h5py's reason}``, ``HDF5 file not found``, ``open in another
            process`` or ``missing datasets``.

    Example:
    >>> with open_hdf5("features.h5", required="schema", what="features file") as handle:  # doctest: +SKIP
    ...     labels = handle["label"][...]
    """
    import h5py

    path = Path(path)
    creating = mode in _CREATING
    if not creating and not path.is_file():
        kind = "a folder" if path.is_dir() else "a path that does not exist"
        raise ValueError(f"{path}: {what} not found (expected an HDF5 file written by stadnet-keras). Received: {kind}")
    options = {"rdcc_nbytes": cache_bytes, "rdcc_nslots": cache_slots, "locking": locking}
    try:
        handle = h5py.File(path, mode, **{key: value for key, value in options.items() if value is not None})
    except BlockingIOError as error:
        if creating:
            raise
        raise ValueError(f"{path}: this {what} is open in another process (HDF5 file lock); wait for that process "
                         f"to finish. Received: {_first_line(error)}") from None
    except OSError as error:
        if creating:
            raise
        raise ValueError(
            f"{path}: this {what} is not a readable HDF5 file (truncated or corrupt? {path.stat().st_size} bytes); "
            f"write it again with the command that made it. Received: {_first_line(error)}"
        ) from None
    if required:
        if isinstance(required, str):
            kind = handle.attrs.get("kind")
            kind = kind.decode("utf-8") if isinstance(kind, bytes) else kind
            required = REQUIRED_EMBEDDINGS if kind == "embeddings" else REQUIRED_FEATURES
        missing = [name for name in required if name not in handle]
        if missing:
            present = sorted(handle.keys())
            handle.close()
            raise ValueError(f"{path}: this {what} lacks the datasets {missing} (truncated or written by another "
                             f"program?). Received: datasets {present}")
    return handle


@contextlib.contextmanager
def read_errors(path, name: str, where: str):
    """Turn h5py's ``OSError`` while reading dataset ``name`` into one line naming the file and the rows.

    Args:
        path: the file, for the message.
        name: the dataset read.
        where: which rows (``"sample 3"``, ``"every sample"``).

    Example:
    >>> with read_errors("features.h5", "pose", "sample 3"):  # doctest: +SKIP
    ...     pose = handle["pose"][3]
    """
    try:
        yield
    except OSError as error:
        raise ValueError(f"{path}: dataset {name!r} ({where}) is not readable (truncated or corrupt file?); write it "
                         f"again with the command that made it. Received: {_first_line(error)}") from None
