"""``stadnet train-depth``: train the depth estimators f_n, f_l, f_r.

The data sources, the split and the outputs are described in
:mod:`stadnet_keras.training.depth`.

Example:
    ``stadnet train-depth --synthetic 120000 --out weights/depth --seed 0``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stadnet_keras.commands.options import add_progress_option


def _widths(text: str) -> tuple:
    try:
        widths = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers. Received: {text!r}") from None
    if not widths or min(widths) <= 0:
        raise argparse.ArgumentTypeError(f"expected positive widths. Received: {text!r}")
    return widths


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``stadnet train-depth``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--pairs", type=Path, help="HDF5 pairs file: body (N,25,3) or x_n/x_l/x_r, "
                        "plus neck_depth, left_hand_depth, right_hand_depth (N,) metres")
    source.add_argument("--synthetic", type=int, metavar="N", help="train on N physically generated pairs")
    parser.add_argument("--out", type=Path, required=True, help="output directory (e.g. weights/depth)")
    parser.add_argument("--epochs", type=int, default=60, help="maximum epochs per estimator (default 60)")
    parser.add_argument("--seed", type=int, default=0, help="seed of data, split and initialisation (default 0)")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--hidden-units", type=_widths, default=None,
                        help="comma-separated hidden widths (default 128,128,128,128,64,64,64,64)")
    parser.add_argument("--dropout", type=float, default=0.0)
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    parser.add_argument("--patience", type=int, default=6, help="early-stopping patience (epochs)")
    parser.add_argument("--layout", choices=("paper", "released"), default="paper", help="97-d layout of x_n")
    parser.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget per estimator")
    parser.add_argument("--overwrite", action="store_true", help="retrain estimators already in --out")
    add_progress_option(parser)


def command_line(args) -> str:
    """The ``stadnet train-depth ...`` command of the parsed arguments (recorded in metrics.json)."""
    parts = ["stadnet", "train-depth"]
    parts += ["--pairs", str(args.pairs)] if args.pairs is not None else ["--synthetic", str(args.synthetic)]
    parts += ["--out", str(args.out), "--epochs", str(args.epochs), "--seed", str(args.seed)]
    defaults = {"batch_size": 256, "hidden_units": None, "dropout": 0.0, "learning_rate": 1e-3,
                "patience": 6, "layout": "paper", "max_minutes": None}
    for key, default in defaults.items():
        value = getattr(args, key)
        if value != default:
            value = ",".join(map(str, value)) if key == "hidden_units" else value
            parts += [f"--{key.replace('_', '-')}", str(value)]
    return " ".join(parts)


def run(args) -> int:
    """Runs ``stadnet train-depth``; returns the exit status."""
    from stadnet_keras.training.depth import train_depth_estimators
    from stadnet_keras.training.progress import keras_verbosity

    document = train_depth_estimators(
        args.out, pairs=args.pairs, synthetic=args.synthetic, seed=args.seed, epochs=args.epochs,
        batch_size=args.batch_size, hidden_units=args.hidden_units, dropout=args.dropout,
        learning_rate=args.learning_rate, patience=args.patience, layout=args.layout,
        max_minutes=args.max_minutes, overwrite=args.overwrite, command=command_line(args),
        verbose=keras_verbosity(args.progress),
    )
    for name, result in document["estimators"].items():
        print(f"{name}: RMSE {result['rmse_cm']:.1f} cm, MSE {result['mse_m2']:.3e} m^2 "
              f"(held-out {result['n_test']} rows)")
    print(f"wrote {args.out}")
    return 0
