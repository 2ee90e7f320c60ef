"""Data sets, splits, preparation into HDF5, streaming readers, the synthetic set.

Modules:

- :mod:`~stadnet_keras.data.records`: :class:`VideoRecord`, class subsets, hold-outs;
- :mod:`~stadnet_keras.data.isogd`: IsoGD lists, ``official`` / ``paper`` splits;
- :mod:`~stadnet_keras.data.manifest`: manifest CSV, folder-per-class layouts;
- :mod:`~stadnet_keras.data.synthetic`: ``stadnet synth``;
- :mod:`~stadnet_keras.data.sequences`: symmetric pad / trim to 40 frames;
- :mod:`~stadnet_keras.data.hdf5`: features / embeddings files (writers, readers);
- :mod:`~stadnet_keras.data.sources`: the data sources of ``stadnet prepare`` (IsoGD, manifest, folder);
- :mod:`~stadnet_keras.data.prepare`, :mod:`~stadnet_keras.data.merge`: ``stadnet prepare`` / ``merge``;
- :mod:`~stadnet_keras.data.prepare_video`: one video of ``prepare`` (decode, pose, features, its part);
- :mod:`~stadnet_keras.data.parts`: ``prepare``'s work folder, part schema and disk meter;
- :mod:`~stadnet_keras.data.store`: where ``prepare`` puts finished videos (parts, the store, ``OUT``);
- :mod:`~stadnet_keras.data.shards`, :mod:`~stadnet_keras.data.provenance`: ``--shard i/n``; recorded
  settings, attributes and provenance;
- :mod:`~stadnet_keras.data.prepare_embed`: ``prepare --embed``;
- :mod:`~stadnet_keras.data.chunks`: copying samples between HDF5 files as stored chunks;
- :mod:`~stadnet_keras.data.readers`: ``tf.data`` readers (the only module importing TensorFlow).

Names are imported lazily, so ``import stadnet_keras.data`` stays light.
"""

from stadnet_keras.exports import lazy_exports

_PUBLIC = {
    "VideoRecord": "records",
    "ClassSubset": "records",
    "STATIC_CLASS_NAMES": "records",
    "top_classes": "records",
    "top_classes_subset": "records",
    "stratified_holdout": "records",
    "load_isogd": "isogd",
    "read_isogd_list": "isogd",
    "paper_split": "isogd",
    "load_manifest": "manifest",
    "load_folder_dataset": "manifest",
    "write_manifest": "manifest",
    "write_synthetic_dataset": "synthetic",
    "pad_or_trim": "sequences",
    "valid_mask": "sequences",
    "SampleFile": "hdf5",
    "features_writer": "hdf5",
    "embeddings_writer": "hdf5",
    "read_attributes": "hdf5",
    "check_file": "hdf5",
    "prepare_dataset": "prepare",
    "merge_files": "merge",
    "features_dataset": "readers",
    "embeddings_dataset": "readers",
    "select_indices": "readers",
    "holdout_indices": "readers",
    "top_classes_in_file": "readers",
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, {name: '.' + module for name, module in _PUBLIC.items()})
