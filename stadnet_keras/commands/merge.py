"""``stadnet merge``: join sharded features (or embeddings) files into one.

The checks and the copy are :func:`stadnet_keras.data.merge.merge_files`.

Example:
    ``stadnet merge --out features.h5 features.shard-*-of-4.h5``
"""

from __future__ import annotations

import argparse

from stadnet_keras.commands.options import add_wait_option


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet merge``."""
    parser.add_argument("inputs", nargs="+", help="shard files (features.shard-1-of-4.h5 ...)")
    parser.add_argument("--out", required=True, help="merged file")
    add_wait_option(parser)


def run(args) -> int:
    """Runs ``stadnet merge``; returns the exit status."""
    from stadnet_keras.commands.options import check_output_file
    from stadnet_keras.data.hdf5 import open_hdf5
    from stadnet_keras.data.merge import merge_files

    check_output_file(args.out, "--out", "features.h5")
    out = merge_files(args.inputs, args.out, wait=args.wait)
    with open_hdf5(out, what="merged file") as handle:
        count = handle["label"].shape[0]
    print(f"merge: {len(args.inputs)} files -> {out} ({count} samples)")
    return 0
