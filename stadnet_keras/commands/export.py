"""``stadnet export``: a trained run as TensorFlow SavedModel, LiteRT / TFLite, ONNX or a preset, with a model card.

The work is :func:`stadnet_keras.inference.export.export_run` (formats, file names, the
model card and its parity check are described there; the preset layout in
:mod:`stadnet_keras.models.presets`); this module parses the command line.

Example:
    ``stadnet export --run runs/demo/train --format onnx --part head --out exports/``
    ``stadnet export --run RUN --format tflite --part detector --quantize float16 --out exports/``
    ``stadnet export --run RUN --format preset --out presets/`` (then ``--run presets/head.preset``)
"""

from __future__ import annotations

import argparse


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet export``."""
    from stadnet_keras.inference.export import PARTS  # NumPy only, no TensorFlow
    from stadnet_keras.inference.export_formats import DEFAULT_OPSET, FORMATS, QUANTIZATIONS

    parser.add_argument("--run", required=True, metavar="RUN",
                        help="training run directory (head.keras, static_detector.keras, ...) or a preset")
    parser.add_argument("--format", required=True, choices=list(FORMATS),
                        help="; ".join(f"{name}: {FORMATS.help(name)}" for name in FORMATS))
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the exported model and its .card.json")
    parser.add_argument("--part", default="head", choices=PARTS,
                        help="head (on precomputed embeddings), detector (one hand crop) or full (crops + pose); default "
                             "head (a preset holds all of them; the part is what its card's parity check runs)")
    parser.add_argument("--batch-size", type=int, default=None,
                        help="fixed batch size (tflite: default 1, it needs one; savedmodel / onnx: free by default)")
    parser.add_argument("--quantize", default=None, choices=QUANTIZATIONS,
                        help="tflite only: float16 weights (half the file) or dynamic-int8 (a quarter)")
    parser.add_argument("--opset", type=int, default=DEFAULT_OPSET, help=f"ONNX opset (default {DEFAULT_OPSET})")
    parser.add_argument("--no-verify", action="store_true",
                        help="skip running the export with its own runtime against Keras (the card's parity entry)")


def run(args) -> int:
    """Runs ``stadnet export``; prints where the model and its card are, and the parity found."""
    import os

    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    from stadnet_keras.inference.export import card_path, export_run

    card = export_run(args.run, args.out, format=args.format, part=args.part, batch_size=args.batch_size,
                      quantize=args.quantize, opset=args.opset, verify=not args.no_verify)
    path = os.path.join(args.out, card["file"])
    line = f"export: {args.part} -> {path} (card {card_path(path)})"
    if "parity" in card:
        worst = max(card["parity"]["max_scaled_difference"].values())
        line += f"; largest difference from Keras {worst:.2e} (scaled: outputs in [0, 1] absolute, embeddings relative)"
    print(line)
    return 0
