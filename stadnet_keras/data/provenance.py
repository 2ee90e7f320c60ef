"""What a ``stadnet prepare`` run records about how its output was made: settings, attributes, provenance.

- :func:`preparation_settings`: the settings that change features, as recorded in the
  work folder (``OUT.parts/config.json``), in every part and in ``OUT``'s ``config``
  attribute; a rerun, a part or an earlier output is reused only with equal settings.
- :func:`source_provenance`: ``dataset`` / ``synthetic`` / ``split_scheme`` of the file,
  from the data-source description; :func:`split_scheme` names how its splits were made,
  :func:`file_split_scheme` reads it back from a file (also one written before drawn
  splits were named).
- :func:`output_attributes`: the attributes of the features (or ``--embed``: embeddings)
  file of a run.

Example:
>>> from stadnet_keras.config import PreparationConfig
>>> preparation_settings(PreparationConfig(crop_size=75))["size"]
75
"""

from __future__ import annotations

import json
import re
from pathlib import Path

#: what :func:`stadnet_keras.data.records.assign_splits` reported -> the scheme's name (``{seed}``: its seed)
_DRAWN_SPLITS = (
    ("per class, a seeded fraction", "per-class seed {seed}"),
    ("by subject", "by-subject seed {seed}"),
    ("no hold-out", "train-only"),
)


def preparation_settings(config) -> dict:
    """The settings of ``config`` that change features, as JSON values (the keys files record).

    Args:
        config: the :class:`~stadnet_keras.config.PreparationConfig` of the run.

    Returns:
        ``size`` (the crop side), ``layout``, ``sequence_length``, ``min_frames``,
        ``pose_root``, ``static_labels``, ``depth_weights``, ``filter``, ``mediapipe``,
        ``person``; the crop encoding, its JPEG quality and ``embed`` only where they are
        not the default (``lzf``, no embedding), so files prepared before these settings
        existed keep their settings.
    """
    settings = json.loads(json.dumps({
        "size": config.crop_size, "layout": config.layout, "sequence_length": config.sequence_length,
        "min_frames": config.min_frames, "pose_root": config.pose_root, "static_labels": config.static_labels,
        "depth_weights": config.depth_weights, "filter": config.filter, "mediapipe": config.mediapipe,
        "person": config.person, "crop_encoding": config.crop_encoding, "jpeg_quality": config.jpeg_quality,
        "embed": config.embed,
    }))
    if settings["crop_encoding"] != "jpeg":
        del settings["jpeg_quality"]
    if settings["crop_encoding"] == "lzf":
        del settings["crop_encoding"]
    if settings["embed"] is None:
        del settings["embed"]
    return settings


def split_scheme(source: dict) -> str:
    """How the splits of a data source were made, as the files name it (their ``split_scheme``).

    - ``paper``: the paper's random re-split (``--split paper``, IsoGD or own data);
    - ``official``: the splits the source lists (IsoGD's lists, a manifest's ``split``
      column, ``ROOT/<split>/<label>/`` folders);
    - for own data without splits, those :func:`~stadnet_keras.data.records.assign_splits`
      drew: ``per-class seed N`` (a seeded fraction of each class's clips), ``by-subject
      seed N`` (whole subjects held out), ``train-only`` (``--split-by none``).

    Args:
        source: the data-source description (``kind``, ``split``, and for own data
            ``splits``, the line :func:`~stadnet_keras.data.manifest.load_custom_records`
            reported).

    Example:
    >>> split_scheme({"kind": "folder", "split": "official",
    ...               "splits": "per class, a seeded fraction of the clips (seed 7): valid 0.15, test 0.15"})
    'per-class seed 7'
    >>> split_scheme({"kind": "isogd", "split": "paper"}), split_scheme({})
    ('paper', 'official')
    """
    split = str(source.get("split") or "official")
    drawn = str(source.get("splits") or "")
    if split != "official" or source.get("kind") not in ("folder", "manifest"):
        return split
    seed = re.search(r"\(seed (-?\d+)\)", drawn)
    for start, name in _DRAWN_SPLITS:
        if drawn.startswith(start):
            return name.format(seed=seed.group(1) if seed else "?")
    return split


def file_split_scheme(attrs: dict) -> str:
    """The split scheme of a features or embeddings file from its decoded attributes.

    Its ``split_scheme``, except in a file written before drawn splits were named: such a
    file says ``official`` for own data whose splits ``prepare`` drew; the source
    description it records (its ``config`` attribute) names them (:func:`split_scheme`).
    """
    recorded = str(attrs.get("split_scheme") or "official")
    config = attrs.get("config")
    if isinstance(config, str):
        try:
            config = json.loads(config)
        except ValueError:
            config = None
    source = config.get("source") if isinstance(config, dict) else None
    if recorded == "official" and isinstance(source, dict):
        return split_scheme(source)
    return recorded


def source_provenance(source: dict) -> dict:
    """The provenance attributes of a features file, from its data-source description.

    Stated once, when the file is written, from what ``prepare`` reads (never guessed
    later from names):

    - ``dataset``: ``source["dataset"]`` when given, else ``chalearn`` for an IsoGD
      source (``kind = "isogd"``) and ``custom`` for a manifest or a folder;
    - ``synthetic``: ``source["synthetic"]`` when given, else whether the source folder
      (``root``, or the manifest's folder) holds the ``synth.json`` that ``stadnet
      synth`` writes beside the set it generates;
    - ``split_scheme``: how the splits were made (:func:`split_scheme`): ``official``
      (as the source lists them; also when not stated), ``paper``, or the drawn splits of
      own data (``per-class seed 7``, ...).

    Args:
        source: the ``description`` given to :func:`~stadnet_keras.data.prepare.prepare_dataset`
            (``kind``, ``root`` or ``path``, ``split``, ...).

    Returns:
        ``{"dataset", "synthetic", "split_scheme"}`` for
        :func:`stadnet_keras.data.hdf5.features_writer`.
    """
    kind = source.get("kind")
    dataset = source.get("dataset") or ("chalearn" if kind == "isogd" else "custom")
    synthetic = source.get("synthetic")
    if synthetic is None:
        folder = source.get("root") or (Path(str(source["path"])).parent if source.get("path") else None)
        synthetic = folder is not None and (Path(str(folder)) / "synth.json").is_file()
    return {"dataset": str(dataset), "synthetic": bool(synthetic), "split_scheme": split_scheme(source)}


def output_attributes(config, class_names, description: dict, shard=None) -> dict:
    """The attributes of the features file of a run (before ``fps`` and the pose statistics).

    Args:
        config: the run's :class:`~stadnet_keras.config.PreparationConfig`.
        class_names: names of the classes (index = label).
        description: ``{"prepare": preparation settings, "source": data-source description}``.
        shard: ``(i, n)`` of a sharded run, else ``None``.
    """
    from stadnet_keras.data.hdf5 import base_attributes

    attrs = base_attributes("features", config.sequence_length, config.crop_size, config.layout, class_names,
                            description, 0.0, **source_provenance(description.get("source") or {}))
    if config.embed:  # prepare --embed: the attributes `stadnet embed` would write (prepare_embed)
        from stadnet_keras.data.prepare_embed import embedded_attributes

        attrs = embedded_attributes(config, attrs)
    if shard is not None:
        attrs["shard"] = f"{shard[0]}/{shard[1]}"
    return attrs


__all__ = ["file_split_scheme", "output_attributes", "preparation_settings", "source_provenance", "split_scheme"]
