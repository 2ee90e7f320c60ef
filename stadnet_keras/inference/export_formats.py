"""Export formats: how a Keras model is written as TensorFlow SavedModel, LiteRT (TFLite), ONNX or a preset, and run back.

Each format is a class following :class:`ExportFormat` (how to write it, recognise it,
run it with its own runtime, and which converter versions a model card records),
registered in :data:`FORMATS` under its ``--format`` name: adding a format is
registering one such class, and :func:`export_model`, :class:`ExportedModel`, ``stadnet
export --format`` and the model card of :mod:`stadnet_keras.inference.export` know it.
How each format is made (no hand-written graph code; the tools Keras and TensorFlow
provide, and ``tf2onnx`` for ONNX):

- ``savedmodel``: :class:`keras.export.ExportArchive` with one ``serve`` endpoint taking a
  dict of the model's inputs and returning a dict of its outputs (signature
  ``serving_default``); batch dimension free (or ``batch_size``).
- ``tflite``: the TFLite converter on a SavedModel of the same endpoint. The batch size
  is fixed (default 1): the converter lowers the recurrent loop only with a static element
  shape, and a free batch leaves a ``TensorListReserve`` it cannot lower. ``quantize``:
  ``float16`` (weights stored as float16, half the file) or ``dynamic-int8`` (int8 weights,
  activations quantised per call, a quarter of the file).
- ``onnx``: ``tf2onnx.convert.from_function`` on the same endpoint (opset 17 by default);
  the LSTM / GRU blocks become ONNX ``LSTM`` / ``GRU`` nodes; batch dimension free. The
  class names are also stored in the file's metadata (``metadata_props``).
- ``preset``: the whole run (head, detector, class names, settings, depth estimators,
  metadata) as a :mod:`stadnet_keras.models.presets` folder, whatever the part; run back
  with Keras (the part recorded in its ``metadata.json``), so its parity check is the
  preset loaded from disk against the run.

NumPy at import; TensorFlow and the converters are imported when a format is written or run.

Example:
>>> export_model(head, "exports/head.onnx", "onnx")                                   # doctest: +SKIP
>>> model = load_exported("exports/head.onnx")                                      # doctest: +SKIP
>>> model({"left_embedding": left, "right_embedding": right, "pose": pose})["dynamic_gesture"]  # doctest: +SKIP
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import tempfile
from pathlib import Path
from typing import Callable, NamedTuple, Protocol

import numpy as np

from stadnet_keras.registry import Registry

#: TFLite post-training quantisations
QUANTIZATIONS = ("float16", "dynamic-int8")
DEFAULT_OPSET = 17


# --------------------------------------------------------------------------- models and signatures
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


def _package_version(distribution: str) -> str | None:
    """The installed version of ``distribution``, or ``None`` when it is not installed."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


# --------------------------------------------------------------------------- formats
class Runtime(NamedTuple):
    """An exported file opened with its own runtime: its inputs, its outputs, and ``run(arrays) -> outputs``."""

    inputs: dict[str, tuple[tuple, str]]
    output_names: list[str]
    run: Callable[[dict], dict]


class ExportFormat(Protocol):
    """What an export format provides (registered in :data:`FORMATS`; built without arguments)."""

    #: suffix of the exported file or folder (``head<suffix>``)
    suffix: str
    #: its name in messages
    title: str
    #: the batch size of an export when none is given (``None``: free)
    default_batch_size: int | None
    #: the post-training quantisations it offers (a subset of :data:`QUANTIZATIONS`)
    quantizations: tuple[str, ...]

    def write(self, model, path: Path, batch_size: int | None, quantize: str | None, opset: int, metadata: dict) -> None:
        """Write ``model`` to ``path`` atomically (options already checked by :func:`check_options`)."""

    def recognizes(self, path: Path) -> bool:
        """Whether an existing ``path`` is an export in this format."""

    def load(self, path: Path, num_threads: int | None) -> Runtime:
        """Open ``path`` with the format's own runtime."""

    def versions(self, opset: int) -> dict:
        """The converter and runtime versions a model card records (beside TensorFlow, Keras and NumPy)."""


#: export format name -> class following :class:`ExportFormat` (``help``: what the export is)
FORMATS = Registry("export format", ExportFormat)


def export_format(name: str) -> ExportFormat:
    """The :class:`ExportFormat` registered as ``name``."""
    return FORMATS.get(name)()


class _Format:
    """Defaults of an :class:`ExportFormat`: a free batch, no quantisation, recognised by its suffix."""

    suffix = ""
    default_batch_size = None
    quantizations = ()

    def recognizes(self, path) -> bool:
        return path.suffix == self.suffix

    def versions(self, opset) -> dict:
        return {}


@FORMATS.register("savedmodel", help="a TensorFlow SavedModel folder")
class SavedModelFormat(_Format):
    suffix = ".savedmodel"
    title = "SavedModel"

    def write(self, model, path, batch_size, quantize, opset, metadata) -> None:
        from stadnet_keras.io import atomic_directory

        with atomic_directory(path) as folder:
            _write_savedmodel(model, folder, batch_size)

    def recognizes(self, path) -> bool:
        return (path / "saved_model.pb").is_file()  # any SavedModel folder, whatever its name

    def load(self, path, num_threads) -> Runtime:
        import tensorflow as tf

        function = tf.saved_model.load(str(path)).signatures["serving_default"]
        _, specs = function.structured_input_signature

        def run(arrays):
            outputs = function(**{name: tf.constant(array) for name, array in arrays.items()})
            return {name: np.asarray(value) for name, value in outputs.items()}

        return Runtime({name: (tuple(spec.shape), spec.dtype.name) for name, spec in specs.items()},
                       sorted(function.structured_outputs), run)


@FORMATS.register("tflite", help="a LiteRT (TFLite) .tflite file")
class TFLiteFormat(_Format):
    suffix = ".tflite"
    title = "TFLite"
    default_batch_size = 1  # the converter lowers the recurrent loop only with a static batch
    quantizations = QUANTIZATIONS

    def write(self, model, path, batch_size, quantize, opset, metadata) -> None:
        from stadnet_keras.io import atomic_write_bytes

        atomic_write_bytes(path, _tflite_bytes(model, batch_size or self.default_batch_size, quantize))

    def load(self, path, num_threads) -> Runtime:
        try:  # LiteRT, the interpreter TensorFlow points to (tf.lite.Interpreter is deprecated in 2.20)
            from ai_edge_litert.interpreter import Interpreter
        except ImportError:
            import tensorflow as tf

            Interpreter = tf.lite.Interpreter
        runner = Interpreter(model_path=str(path), num_threads=num_threads).get_signature_runner("serving_default")
        inputs = {name: (tuple(int(v) for v in item["shape"]), np.dtype(item["dtype"]).name)
                  for name, item in runner.get_input_details().items()}

        def run(arrays):
            return {name: np.asarray(value) for name, value in runner(**arrays).items()}

        return Runtime(inputs, sorted(runner.get_output_details()), run)

    def versions(self, opset) -> dict:
        return {"ai_edge_litert": _package_version("ai-edge-litert")}


@FORMATS.register("onnx", help="an .onnx file (tf2onnx, run with onnxruntime)")
class OnnxFormat(_Format):
    suffix = ".onnx"
    title = "ONNX"

    def write(self, model, path, batch_size, quantize, opset, metadata) -> None:
        from stadnet_keras.io import atomic_write_bytes

        atomic_write_bytes(path, _onnx_bytes(model, batch_size, opset, metadata))

    def load(self, path, num_threads) -> Runtime:
        try:
            import onnxruntime
        except ImportError as error:
            raise ValueError(f"running ONNX needs onnxruntime: pip install 'stadnet-keras[export]'. Received: {error}") from None
        options = onnxruntime.SessionOptions()
        if num_threads:
            options.intra_op_num_threads = int(num_threads)
        session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        inputs = {item.name: (tuple(d if isinstance(d, int) else None for d in item.shape), "float32")
                  for item in session.get_inputs()}
        output_names = [item.name for item in session.get_outputs()]

        def run(arrays):
            return dict(zip(output_names, (np.asarray(value) for value in session.run(output_names, arrays))))

        return Runtime(inputs, output_names, run)

    def versions(self, opset) -> dict:
        return {"tf2onnx": _package_version("tf2onnx"), "onnx": _package_version("onnx"),
                "onnxruntime": _package_version("onnxruntime"), "opset": int(opset)}


@FORMATS.register("preset", help="a stadnet-keras preset folder (StaDNetHead.from_preset; predict / stream --run)")
class PresetFormat(_Format):
    """The whole run as a preset (:mod:`stadnet_keras.models.presets`), whatever the part.

    It is written from the run or preset (``metadata["source_run"]``, :func:`~stadnet_keras.training.run_directory.open_run`):
    head, static detector, class names, layout, the depth estimators the run's data were
    prepared with (the shipped ones when it names none), and the run's source, training data
    and metrics; without a run, from the model given (a head, or a full model with its
    detector). ``metadata.json`` records the part, which the runtime runs with Keras.
    """

    suffix = ".preset"
    title = "preset"

    def write(self, model, path, batch_size, quantize, opset, metadata) -> None:
        from stadnet_keras.depth.estimators import default_weights_directory
        from stadnet_keras.models.presets import save_preset
        from stadnet_keras.training.run_directory import open_run

        if not metadata.get("source_run"):  # a model alone (export_model): what it holds, and the names given
            part = metadata.get("part") or ("full" if hasattr(model, "to_head") else "head")
            save_preset(path, model, class_names=metadata.get("class_names"), metadata={"part": part})
            return
        run = open_run(metadata["source_run"])
        head = run.load_head()
        save_preset(path, head, static_detector=run.load_static_detector(), class_names=run.class_names(head.num_classes),
                    layout=run.layout(), depth_estimators=run.depth_weights() or default_weights_directory(),
                    metadata={"part": metadata.get("part", "head"), **run.model_metadata()})

    def recognizes(self, path) -> bool:
        from stadnet_keras.models.presets import is_preset

        return is_preset(path)

    def load(self, path, num_threads) -> Runtime:
        from stadnet_keras.models.presets import Preset
        from stadnet_keras.models.stadnet import StaDNet

        preset = Preset(path)
        part = preset.metadata.get("part", "head")
        if part == "detector":
            model = preset.load_static_detector()
        elif part == "full":
            model = StaDNet.from_head(preset.load_head(), preset.load_static_detector())
        else:
            model = preset.load_head()
        serve = _serving_function(model)

        def run(arrays):
            import keras

            return {name: np.asarray(keras.ops.convert_to_numpy(value)) for name, value in serve(arrays).items()}

        return Runtime(input_specs(model), sorted(model.output_names), run)

    def versions(self, opset) -> dict:
        from stadnet_keras.models.presets import PRESET_VERSION

        return {"preset_version": PRESET_VERSION}


def export_model(model, path, format: str, batch_size: int | None = None, quantize: str | None = None,
                 opset: int = DEFAULT_OPSET, metadata: dict | None = None) -> Path:
    """Export one Keras model in ``format`` to ``path`` (written atomically).

    Args:
        model: a Keras model (head, detector or full StaDNet; any functional model with
            named inputs).
        path: the file (``.tflite``, ``.onnx``) or folder (SavedModel) to write.
        format: a name of :data:`FORMATS` (``"savedmodel"``, ``"tflite"``, ``"onnx"``).
        batch_size: fixed batch dimension; ``None`` leaves it free (SavedModel, ONNX);
            TFLite needs one and defaults to 1.
        quantize: TFLite only: ``None``, ``"float16"`` or ``"dynamic-int8"``.
        opset: ONNX opset.
        metadata: ONNX only: ``metadata_props`` to store (values JSON-encoded).

    Returns:
        ``path``.
    """
    check_options(format, batch_size, quantize)
    path = Path(path)
    export_format(format).write(model, path, batch_size, quantize, opset, metadata or {})
    return path


def check_options(format: str, batch_size: int | None, quantize: str | None) -> None:
    """One-line errors for an unknown format, a bad batch size, or a quantisation the format does not offer."""
    if format not in FORMATS:
        raise ValueError(f"`format` must be one of {', '.join(FORMATS)}. Received: format={format!r}")
    if batch_size is not None and (isinstance(batch_size, bool) or int(batch_size) < 1):
        raise ValueError(f"`batch_size` must be a positive integer or None. Received: batch_size={batch_size!r}")
    if quantize is not None and quantize not in QUANTIZATIONS:
        raise ValueError(f"`quantize` must be one of {', '.join(QUANTIZATIONS)}. Received: quantize={quantize!r}")
    if quantize is not None and quantize not in export_format(format).quantizations:
        offering = " / ".join(export_format(name).title for name in FORMATS if quantize in export_format(name).quantizations)
        raise ValueError(f"quantisation is a {offering} option. Received: quantize={quantize!r} with format={format!r}")


# --------------------------------------------------------------------------- runtimes
class ExportedModel:
    """An exported file run with its own runtime: TF SavedModel, the LiteRT/TFLite interpreter, onnxruntime.

    Args:
        path: a ``.savedmodel`` folder (any SavedModel folder), a ``.tflite`` or an ``.onnx``
            file: the first format of :data:`FORMATS` that recognises it.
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
        self.format = next((name for name in FORMATS if export_format(name).recognizes(self.path)), None)
        if self.format is None:
            expected = ", ".join(FORMATS.help(name) for name in FORMATS)
            raise ValueError(f"{self.path}: expected {expected}. Received: {self.path.name}")
        self._runtime = export_format(self.format).load(self.path, num_threads)
        self.inputs = self._runtime.inputs
        self.output_names = self._runtime.output_names

    def __call__(self, inputs: dict) -> dict[str, np.ndarray]:
        missing = sorted(set(self.inputs) - set(inputs))
        if missing:
            raise ValueError(f"{self.path}: inputs {missing} are missing. Received: {sorted(inputs)}")
        return self._runtime.run({name: np.ascontiguousarray(inputs[name], dtype=np.float32) for name in self.inputs})


def load_exported(path, num_threads: int | None = None) -> ExportedModel:
    """:class:`ExportedModel` of ``path`` (SavedModel folder, ``.tflite`` or ``.onnx``)."""
    return ExportedModel(path, num_threads=num_threads)


__all__ = [
    "DEFAULT_OPSET",
    "FORMATS",
    "QUANTIZATIONS",
    "ExportFormat",
    "ExportedModel",
    "Runtime",
    "check_options",
    "export_format",
    "export_model",
    "input_specs",
    "load_exported",
    "savedmodel_to_tflite",
]
