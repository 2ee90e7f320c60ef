"""Export a trained run for deployment: TensorFlow SavedModel, LiteRT (TFLite) and ONNX, each with a model card.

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

How each format is made (no hand-written graph code; the tools Keras and TensorFlow
provide, and ``tf2onnx`` for ONNX):

- ``savedmodel``: :class:`keras.export.ExportArchive` with one ``serve`` endpoint taking a
  dict of the inputs above and returning a dict of the outputs (signature
  ``serving_default``); batch dimension free (or ``batch_size``).
- ``tflite``: the TFLite converter on a SavedModel of the same endpoint. The batch size
  is fixed (default 1): the converter lowers the recurrent loop only with a static element
  shape, and a free batch leaves a ``TensorListReserve`` it cannot lower. ``quantize``:
  ``float16`` (weights stored as float16, half the file) or ``dynamic-int8`` (int8 weights,
  activations quantised per call, a quarter of the file).
- ``onnx``: ``tf2onnx.convert.from_function`` on the same endpoint (opset 17 by default);
  the LSTM / GRU blocks become ONNX ``LSTM`` / ``GRU`` nodes; batch dimension free. The
  class names are also stored in the file's metadata (``metadata_props``).

Every export writes ``<part>.<format>.card.json`` next to the file: the inputs and outputs
with shapes and dtypes, the class names, the preprocessing each input expects, the run
it came from (path, seed, git commit, the source models and their SHA-256), the package and
converter versions, and a parity check (the exported file run with its own runtime on
seeded random inputs against Keras ``predict_on_batch``; a float32 export whose scaled
difference, :func:`parity`, exceeds ``FLOAT32_TOLERANCE`` = 1e-4 is an error).

Example:
>>> card = export_run("runs/demo/train", "exports/", format="onnx", part="head")  # doctest: +SKIP
>>> model = load_exported("exports/head.onnx")                                      # doctest: +SKIP
>>> model({"left_embedding": left, "right_embedding": right, "pose": pose})["dynamic_gesture"]  # doctest: +SKIP
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import logging
import tempfile
from pathlib import Path

import numpy as np

from stadnet_keras.io import file_sha256

#: export formats -> file (or folder) suffix
FORMATS = {"savedmodel": ".savedmodel", "tflite": ".tflite", "onnx": ".onnx"}
#: the parts of a run that can be exported
PARTS = ("head", "detector", "full")
#: TFLite post-training quantisations
QUANTIZATIONS = ("float16", "dynamic-int8")
DEFAULT_OPSET = 17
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


def input_specs(model, batch_size: int | None = None) -> dict[str, tuple[tuple, str]]:
    """``{input name: (shape, dtype)}`` of a model, the batch dimension set to ``batch_size``."""
    tensors = model.input if isinstance(model.input, dict) else {model.inputs[0].name: model.inputs[0]}
    return {name: ((batch_size, *tuple(tensor.shape[1:])), str(tensor.dtype)) for name, tensor in tensors.items()}


def _serving_function(model):
    """``inputs dict -> outputs dict`` in inference mode, with the model's own input and output names."""
    single = not isinstance(model.input, dict)
    input_name = model.inputs[0].name
    output_names = list(model.output_names)

    def serve(inputs):
        outputs = model(inputs[input_name] if single else inputs, training=False)
        if not isinstance(outputs, dict):
            outputs = {output_names[0]: outputs}
        return dict(outputs)

    return serve


def _tensor_specs(model, batch_size):
    import tensorflow as tf

    return {name: tf.TensorSpec(shape, dtype, name=name) for name, (shape, dtype) in input_specs(model, batch_size).items()}


def _write_savedmodel(model, folder: Path, batch_size) -> None:
    import keras

    archive = keras.export.ExportArchive()
    archive.track(model)
    archive.add_endpoint("serve", _serving_function(model), input_signature=[_tensor_specs(model, batch_size)])
    archive.write_out(str(folder), verbose=False)


def savedmodel_to_tflite(folder, quantize: str | None = None) -> bytes:
    """The TFLite flatbuffer of a SavedModel folder (its ``serving_default`` signature), optionally quantised.

    Args:
        folder: a SavedModel with a fixed batch size (see the module docstring).
        quantize: ``None``, ``"float16"`` or ``"dynamic-int8"``.

    Returns:
        The ``.tflite`` file's bytes.
    """
    import tensorflow as tf

    converter = tf.lite.TFLiteConverter.from_saved_model(str(folder))
    if quantize is not None:
        converter.optimizations = [tf.lite.Optimize.DEFAULT]
        if quantize == "float16":
            converter.target_spec.supported_types = [tf.float16]
    return converter.convert()


def _tflite_bytes(model, batch_size: int, quantize: str | None) -> bytes:
    with tempfile.TemporaryDirectory(prefix="stadnet_tflite_") as folder:
        _write_savedmodel(model, Path(folder) / "model", batch_size)
        return savedmodel_to_tflite(Path(folder) / "model", quantize)


def _onnx_bytes(model, batch_size, opset: int, metadata: dict) -> bytes:
    import tensorflow as tf

    try:
        import onnx
        import tf2onnx
    except ImportError as error:
        raise ValueError(
            "ONNX export needs tf2onnx and onnx: pip install 'stadnet-keras[export]'. "
            f"Received: import failed with {error}"
        ) from None
    specs = _tensor_specs(model, batch_size)
    function = tf.function(_serving_function(model), input_signature=[specs])
    logging.getLogger("tf2onnx").setLevel(logging.WARNING)  # its per-step INFO lines
    proto, _ = tf2onnx.convert.from_function(function, input_signature=[specs], opset=int(opset))
    onnx.helper.set_model_props(proto, {key: json.dumps(value) for key, value in metadata.items()})
    return proto.SerializeToString()


def export_model(model, path, format: str, batch_size: int | None = None, quantize: str | None = None,
                 opset: int = DEFAULT_OPSET, metadata: dict | None = None) -> Path:
    """Export one Keras model in ``format`` to ``path`` (written atomically).

    Args:
        model: a Keras model (head, detector or full StaDNet; any functional model with
            named inputs).
        path: the file (``.tflite``, ``.onnx``) or folder (SavedModel) to write.
        format: ``"savedmodel"``, ``"tflite"`` or ``"onnx"``.
        batch_size: fixed batch dimension; ``None`` leaves it free (SavedModel, ONNX);
            TFLite needs one and defaults to 1.
        quantize: TFLite only: ``None``, ``"float16"`` or ``"dynamic-int8"``.
        opset: ONNX opset.
        metadata: ONNX only: ``metadata_props`` to store (values JSON-encoded).

    Returns:
        ``path``.
    """
    from stadnet_keras.io import atomic_directory, atomic_write_bytes

    check_options(format, batch_size, quantize)
    path = Path(path)
    if format == "savedmodel":
        with atomic_directory(path) as folder:
            _write_savedmodel(model, folder, batch_size)
        return path
    if format == "tflite":
        return atomic_write_bytes(path, _tflite_bytes(model, batch_size or 1, quantize))
    return atomic_write_bytes(path, _onnx_bytes(model, batch_size, opset, metadata or {}))


def check_options(format: str, batch_size: int | None, quantize: str | None) -> None:
    """One-line errors for an unknown format, a bad batch size, or quantisation outside TFLite."""
    if format not in FORMATS:
        raise ValueError(f"`format` must be one of {', '.join(FORMATS)}. Received: format={format!r}")
    if batch_size is not None and (isinstance(batch_size, bool) or int(batch_size) < 1):
        raise ValueError(f"`batch_size` must be a positive integer or None. Received: batch_size={batch_size!r}")
    if quantize is not None and quantize not in QUANTIZATIONS:
        raise ValueError(f"`quantize` must be one of {', '.join(QUANTIZATIONS)}. Received: quantize={quantize!r}")
    if quantize is not None and format != "tflite":
        raise ValueError(f"quantisation is a TFLite option. Received: quantize={quantize!r} with format={format!r}")


# --------------------------------------------------------------------------- runtimes
class ExportedModel:
    """An exported file run with its own runtime: TF SavedModel, the LiteRT/TFLite interpreter, onnxruntime.

    Args:
        path: a ``.savedmodel`` folder (any SavedModel folder), a ``.tflite`` or an ``.onnx`` file.
        num_threads: CPU threads of the TFLite interpreter and onnxruntime (``None``: their default).

    Call it with ``{input name: array}``; it returns ``{output name: float32 array}``.

    Example:
    >>> model = ExportedModel("exports/detector.tflite")            # doctest: +SKIP
    >>> model({"image": crops})["static_gesture"].shape             # doctest: +SKIP
    (1, 10)
    """

    def __init__(self, path, num_threads: int | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise ValueError(f"{self.path}: exported model not found. Received: a path that does not exist")
        if self.path.is_dir():
            self.format = "savedmodel"
            import tensorflow as tf

            self._function = tf.saved_model.load(str(self.path)).signatures["serving_default"]
            _, specs = self._function.structured_input_signature
            self.inputs = {name: (tuple(spec.shape), spec.dtype.name) for name, spec in specs.items()}
            self.output_names = sorted(self._function.structured_outputs)
        elif self.path.suffix == ".tflite":
            self.format = "tflite"
            interpreter = _tflite_interpreter(self.path, num_threads)
            self._runner = interpreter.get_signature_runner("serving_default")
            details = self._runner.get_input_details()
            self.inputs = {name: (tuple(int(v) for v in item["shape"]), np.dtype(item["dtype"]).name) for name, item in details.items()}
            self.output_names = sorted(self._runner.get_output_details())
        elif self.path.suffix == ".onnx":
            self.format = "onnx"
            try:
                import onnxruntime
            except ImportError as error:
                raise ValueError(f"running ONNX needs onnxruntime: pip install 'stadnet-keras[export]'. Received: {error}") from None
            options = onnxruntime.SessionOptions()
            if num_threads:
                options.intra_op_num_threads = int(num_threads)
            self._session = onnxruntime.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
            self.inputs = {item.name: (tuple(d if isinstance(d, int) else None for d in item.shape), "float32")
                           for item in self._session.get_inputs()}
            self.output_names = [item.name for item in self._session.get_outputs()]
        else:
            raise ValueError(f"{self.path}: expected a SavedModel folder, a .tflite or an .onnx file. Received: {self.path.name}")

    def __call__(self, inputs: dict) -> dict[str, np.ndarray]:
        missing = sorted(set(self.inputs) - set(inputs))
        if missing:
            raise ValueError(f"{self.path}: inputs {missing} are missing. Received: {sorted(inputs)}")
        arrays = {name: np.ascontiguousarray(inputs[name], dtype=np.float32) for name in self.inputs}
        if self.format == "savedmodel":
            import tensorflow as tf

            outputs = self._function(**{name: tf.constant(array) for name, array in arrays.items()})
            return {name: np.asarray(value) for name, value in outputs.items()}
        if self.format == "tflite":
            return {name: np.asarray(value) for name, value in self._runner(**arrays).items()}
        values = self._session.run(self.output_names, arrays)
        return dict(zip(self.output_names, (np.asarray(value) for value in values)))


def _tflite_interpreter(path: Path, num_threads):
    try:  # LiteRT, the interpreter TensorFlow points to (tf.lite.Interpreter is deprecated in 2.20)
        from ai_edge_litert.interpreter import Interpreter
    except ImportError:
        import tensorflow as tf

        Interpreter = tf.lite.Interpreter
    return Interpreter(model_path=str(path), num_threads=num_threads)


def load_exported(path, num_threads: int | None = None) -> ExportedModel:
    """:class:`ExportedModel` of ``path`` (SavedModel folder, ``.tflite`` or ``.onnx``)."""
    return ExportedModel(path, num_threads=num_threads)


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
def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def _preprocessing(part: str, artifacts) -> dict[str, str]:
    steps = artifacts.sequence_length
    size = artifacts.image_size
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
    from stadnet_keras.training.run_directory import RunDirectory

    run = RunDirectory(artifacts.run_dir)
    info = run.provenance() if run.file(run.RUN_INFO).is_file() else {}
    models = {}
    for name, path in (("head", run.model_path()), ("static_detector", run.static_detector_path())):
        models[name] = {"file": str(Path(path).resolve()), "sha256": file_sha256(path)}
    return {"path": str(run.path.resolve()), "seed": info.get("seed"), "git_commit": info.get("git_commit"),
            "trained_with": info.get("version"), "started": info.get("started"), "models": models}


def model_card(artifacts, part: str, format: str, path: Path, model, batch_size, quantize, opset) -> dict:
    """The model card of one export (see the module docstring)."""
    import keras
    import tensorflow as tf

    from stadnet_keras import __version__

    outputs = {}
    for name, tensor in (model.output.items() if isinstance(model.output, dict) else [(model.output_names[0], model.output)]):
        outputs[name] = tensor
    versions = {"stadnet_keras": __version__, "tensorflow": tf.__version__, "keras": keras.__version__,
                "numpy": np.__version__}
    if format == "onnx":
        versions.update({"tf2onnx": _version("tf2onnx"), "onnx": _version("onnx"), "onnxruntime": _version("onnxruntime"),
                         "opset": int(opset)})
    if format == "tflite":
        versions["ai_edge_litert"] = _version("ai-edge-litert")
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
        "image_size": artifacts.image_size if part != "head" else None,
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
        format: ``"savedmodel"``, ``"tflite"`` or ``"onnx"``.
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
    if format == "tflite" and batch_size is None:
        batch_size = 1
    name = part if quantize is None else f"{part}.{quantize}"
    path = Path(out_dir) / f"{name}{FORMATS[format]}"
    metadata = {"part": part, "class_names": list(artifacts.class_names) if part != "detector" else None,
                "static_class_names": list(artifacts.static_class_names), "stadnet_keras_card": card_path(path).name}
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
    "FORMATS",
    "PARTS",
    "QUANTIZATIONS",
    "ExportedModel",
    "card_path",
    "export_model",
    "export_run",
    "input_specs",
    "load_exported",
    "output_differences",
    "parity",
    "sample_inputs",
    "savedmodel_to_tflite",
]

