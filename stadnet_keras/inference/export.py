"""Export a trained run for deployment: TensorFlow SavedModel, LiteRT (TFLite), ONNX or a preset, each with a model card.

What is exported (``part``) and what it computes:

============  ======================================  =========================================
part          inputs (float32)                        outputs (float32)
============  ======================================  =========================================
``head``      ``left_embedding``, ``right_embedding``  ``dynamic_gesture`` ``(B, n)`` softmax
              ``(B, T, E)``, ``pose`` ``(B, T, 129)``
``detector``  ``image`` ``(B, S, S, 3)`` in [0, 1]    ``embedding`` ``(B, E)``,
                                                      ``static_gesture`` ``(B, n_static)``
``full``      ``left_hand``, ``right_hand``           ``dynamic_gesture`` ``(B, n)``,
              ``(B, T, S, S, 3)``, ``pose``            ``static_left``, ``static_right``
              ``(B, T, 129)``                          ``(B, T, n_static)``
============  ======================================  =========================================

The formats (``savedmodel``, ``tflite``, ``onnx``, ``preset``), how each is written and run, are
registered in :data:`stadnet_keras.inference.export_formats.FORMATS`.

Every export writes ``<part>.<format>.card.json`` next to the file: the inputs and outputs
with shapes and dtypes, the class names, the preprocessing each input expects, the run
it came from (path, seed, git commit, the source models and their SHA-256), the package and
converter versions, and a parity check (the exported file run with its own runtime on
seeded random inputs against Keras ``predict_on_batch``; a float32 export whose scaled
difference, :func:`parity`, exceeds ``FLOAT32_TOLERANCE`` = 1e-4 is an error).

Example:
>>> card = export_run("runs/demo/train", "exports/", format="onnx", part="head")  # doctest: +SKIP
>>> from stadnet_keras.inference.export_formats import load_exported
>>> model = load_exported("exports/head.onnx")                                      # doctest: +SKIP
>>> model({"left_embedding": left, "right_embedding": right, "pose": pose})["dynamic_gesture"]  # doctest: +SKIP
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np

from stadnet_keras.inference.export_formats import (
    DEFAULT_OPSET,
    ExportedModel,
    check_options,
    export_format,
    export_model,
    input_specs,
    load_exported,
)
from stadnet_keras.io import file_sha256

#: the parts of a run that can be exported
PARTS = ("head", "detector", "full")
#: parity bound of a float32 export against Keras (scaled difference of every output; see :func:`parity`)
FLOAT32_TOLERANCE = 1e-4
CARD_VERSION = 1


# --------------------------------------------------------------------------- models and signatures
def part_model(artifacts, part: str):
    """The Keras model of one ``part`` of a loaded run (:func:`stadnet_keras.inference.load_run`)."""
    if part == "head":
        return artifacts.head
    if part == "detector":
        return artifacts.static_detector
    if part == "full":
        from stadnet_keras.inference.offline import full_model_from_run

        return full_model_from_run(artifacts)
    raise ValueError(f"`part` must be one of {', '.join(PARTS)}. Received: part={part!r}")


# --------------------------------------------------------------------------- parity
def sample_inputs(specs: dict, seed: int = 0) -> dict[str, np.ndarray]:
    """Seeded random inputs for ``specs`` (:func:`input_specs` with a batch size).

    Images are uniform in [0, 1] with the first frame's crop zeroed (an absent hand);
    embeddings are non-negative (ReLU outputs), zero where the crop is; pose features
    are standard normal.
    """
    rng = np.random.default_rng(seed)
    arrays = {}
    for name, (shape, _) in specs.items():
        if name == "pose":
            arrays[name] = rng.normal(size=shape).astype(np.float32)
        elif name.endswith("embedding"):
            arrays[name] = np.abs(rng.normal(size=shape)).astype(np.float32)
        else:
            arrays[name] = rng.random(shape, dtype=np.float32)
        if name != "pose" and len(shape) >= 3 and name != "image":
            arrays[name][:, 0] = 0.0  # frame 0 of each video: hand absent
    return arrays


def output_differences(model, exported: ExportedModel, inputs: dict) -> dict[str, dict[str, float]]:
    """Per output: the largest ``|Keras - export|`` on ``inputs`` and the largest ``|Keras|`` (its scale).

    The reference is Keras ``predict_on_batch``.
    """
    expected = model.predict_on_batch(inputs if isinstance(model.input, dict) else inputs[model.inputs[0].name])
    if not isinstance(expected, dict):
        expected = {model.output_names[0]: expected}
    actual = exported(inputs)
    if set(actual) != set(expected):
        raise ValueError(f"{exported.path}: outputs {sorted(actual)} differ from the model's. Received: {sorted(expected)}")
    return {
        name: {"max_abs_difference": float(np.max(np.abs(np.asarray(expected[name]) - actual[name]))),
               "max_abs_value": float(np.max(np.abs(expected[name])))}
        for name in sorted(expected)
    }


def parity(model, exported: ExportedModel, inputs: dict) -> dict[str, float]:
    """Per output, the largest difference between Keras and the export on ``inputs``, scaled:
    ``max |Keras - export| / max(1, max |Keras|)``.

    For outputs in [0, 1] (the probabilities) this is the absolute difference; for the
    hand embeddings (ReLU outputs, up to a few hundred for a trained detector) it is
    relative to their largest value, which is what float32 rounding scales with.
    """
    return {name: item["max_abs_difference"] / max(1.0, item["max_abs_value"])
            for name, item in output_differences(model, exported, inputs).items()}


# --------------------------------------------------------------------------- model card
def _preprocessing(part: str, artifacts) -> dict[str, str]:
    steps = artifacts.sequence_length
    size = artifacts.crop_size
    sequence = (f"{steps} frames per video: shorter clips get zero frames split symmetrically (floor((T-n)/2) before, "
                "the rest after), longer ones are trimmed symmetrically (stadnet_keras.data.sequences.pad_or_trim)")
    pose = (f"x_dyn: 129-d dynamic pose vector per frame (97-d layout {artifacts.layout!r} + velocities + "
            "accelerations; stadnet_keras.clip.video_features), raw: z-scored inside the model with the training statistics")
    crop = (f"RGB hand crop {size}x{size}, cut along the forearm (stadnet_keras.hands), float32 = uint8 / 255 in [0, 1] "
            "(rescaled to [-1, 1] inside the model); an all-zero crop means the hand is absent")
    if part == "detector":
        return {"image": crop}
    if part == "head":
        embedding = ("the static detector's `embedding` output (this run's static_detector) on that hand's crop in each "
                     "frame; all zeros where the hand is absent and on padding frames")
        return {"left_embedding": embedding, "right_embedding": embedding, "pose": pose, "sequence": sequence}
    return {"left_hand": crop, "right_hand": crop, "pose": pose, "sequence": sequence}


_OUTPUT_MEANING = {
    "dynamic_gesture": "softmax over class_names (the dynamic gesture of the video)",
    "static_gesture": "softmax over static_class_names (the static gesture of the crop)",
    "embedding": "the hand embedding the head consumes (left_embedding / right_embedding)",
    "static_left": "per-frame softmax over static_class_names for the left hand (zeros where absent)",
    "static_right": "per-frame softmax over static_class_names for the right hand (zeros where absent)",
}


def _run_info(artifacts) -> dict:
    from stadnet_keras.training.run_directory import open_run

    run = open_run(artifacts.run_dir)
    models = {name: {"file": str(Path(path).resolve()), "sha256": file_sha256(path)} for name, path in run.model_files().items()}
    return {**run.source(), "models": models}


def model_card(artifacts, part: str, format: str, path: Path, model, batch_size, quantize, opset) -> dict:
    """The model card of one export (see the module docstring)."""
    import keras
    import tensorflow as tf

    from stadnet_keras import __version__

    outputs = {}
    for name, tensor in (model.output.items() if isinstance(model.output, dict) else [(model.output_names[0], model.output)]):
        outputs[name] = tensor
    versions = {"stadnet_keras": __version__, "tensorflow": tf.__version__, "keras": keras.__version__,
                "numpy": np.__version__, **export_format(format).versions(opset)}
    return {
        "card_version": CARD_VERSION,
        "part": part,
        "format": format,
        "file": path.name,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "batch_size": batch_size,
        "quantization": quantize,
        "inputs": [{"name": name, "shape": list(shape), "dtype": dtype}
                   for name, (shape, dtype) in input_specs(model, batch_size).items()],
        "outputs": [{"name": name, "shape": [batch_size, *tensor.shape[1:]], "dtype": str(tensor.dtype),
                     "meaning": _OUTPUT_MEANING.get(name, "")} for name, tensor in outputs.items()],
        "class_names": list(artifacts.class_names) if part != "detector" else None,
        "static_class_names": list(artifacts.static_class_names),
        "preprocessing": _preprocessing(part, artifacts),
        "sequence_length": artifacts.sequence_length if part != "detector" else None,
        "image_size": artifacts.crop_size if part != "head" else None,
        "source_run": _run_info(artifacts),
        "versions": versions,
    }


def card_path(path) -> Path:
    """Where the model card of an export lives: ``<file>.card.json`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".card.json")


def export_run(run_dir, out_dir, format: str = "savedmodel", part: str = "head", batch_size: int | None = None,
               quantize: str | None = None, opset: int = DEFAULT_OPSET, verify: bool = True, artifacts=None) -> dict:
    """Export one part of a training run and write its model card (``stadnet export``).

    Args:
        run_dir: a directory written by ``stadnet train``.
        out_dir: folder for ``<part><suffix>`` and ``<part><suffix>.card.json``
            (``head.onnx``, ``head.onnx.card.json``; ``detector.savedmodel/``; quantised
            TFLite files are named ``<part>.<quantize>.tflite``).
        format: a name of :data:`FORMATS` (``"savedmodel"``, ``"tflite"``, ``"onnx"``, ``"preset"``).
        part: ``"head"``, ``"detector"`` or ``"full"``.
        batch_size: fixed batch size (TFLite: default 1; others: free by default).
        quantize: TFLite only: ``"float16"`` or ``"dynamic-int8"``.
        opset: ONNX opset.
        verify: run the exported file with its own runtime on seeded random inputs and
            compare with Keras (``card["parity"]``); a float32 export whose scaled
            difference (:func:`parity`) exceeds ``FLOAT32_TOLERANCE`` is an error.
        artifacts: an already loaded run (:func:`stadnet_keras.inference.load_run`).

    Returns:
        The model card (also written beside the export).
    """
    from stadnet_keras.inference.offline import load_run
    from stadnet_keras.io import atomic_write_json

    check_options(format, batch_size, quantize)
    if part not in PARTS:
        raise ValueError(f"`part` must be one of {', '.join(PARTS)}. Received: part={part!r}")
    artifacts = artifacts if artifacts is not None else load_run(run_dir)
    model = part_model(artifacts, part)
    if batch_size is None:
        batch_size = export_format(format).default_batch_size
    name = part if quantize is None else f"{part}.{quantize}"
    path = Path(out_dir) / f"{name}{export_format(format).suffix}"
    metadata = {"part": part, "class_names": list(artifacts.class_names) if part != "detector" else None,
                "static_class_names": list(artifacts.static_class_names), "stadnet_keras_card": card_path(path).name,
                "source_run": str(Path(artifacts.run_dir).resolve())}
    export_model(model, path, format, batch_size=batch_size, quantize=quantize, opset=opset, metadata=metadata)
    card = model_card(artifacts, part, format, path, model, batch_size, quantize, opset)
    if verify:
        specs = input_specs(model, batch_size or 2)
        detail = output_differences(model, load_exported(path), sample_inputs(specs))
        differences = {name: item["max_abs_difference"] / max(1.0, item["max_abs_value"]) for name, item in detail.items()}
        card["parity"] = {"max_scaled_difference": differences, "outputs": detail,
                          "inputs": f"seeded random, batch {batch_size or 2}", "reference": "Keras predict_on_batch",
                          "scaled": "max |Keras - export| / max(1, max |Keras|) per output",
                          "tolerance": None if quantize else FLOAT32_TOLERANCE}
        if quantize is None and max(differences.values()) > FLOAT32_TOLERANCE:
            atomic_write_json(card_path(path), card)
            raise ValueError(
                f"{path}: the export disagrees with the Keras model by more than {FLOAT32_TOLERANCE} "
                f"(card written beside it). Received: max scaled differences {differences}"
            )
    atomic_write_json(card_path(path), card)
    return card


__all__ = [
    "FLOAT32_TOLERANCE",
    "PARTS",
    "card_path",
    "export_run",
    "model_card",
    "output_differences",
    "parity",
    "part_model",
    "sample_inputs",
]

