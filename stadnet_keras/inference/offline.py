"""Offline recognition of whole clips (:class:`Recognizer`) and the run loading it shares with the live path.

Offline, one clip: pose (MediaPipe Holistic, or OpenPose JSON) -> skeleton filter ->
depth -> ``x_dyn`` and oriented hand crops (:func:`stadnet_keras.clip.video_features`)
-> symmetric pad / trim to ``T`` -> full StaDNet -> top-k dynamic gestures and per-frame
static gestures of each hand.

Live (:class:`~stadnet_keras.inference.live.StreamRecognizer`, :mod:`.live`), a stream of
frames: the skeleton filter runs in its streaming form, each filtered
frame's two hand crops go through the static detector once and their embeddings are
kept in a ring buffer, so a new frame costs two CNN passes, never a whole window. A
motion-energy spotter (:mod:`stadnet_keras.spotting`) cuts the stream into gestures;
each closed segment is classified by the StaDNet head on the cached embeddings.

Both read a training run directory through
:class:`~stadnet_keras.training.run_directory.RunDirectory` (:func:`load_run`).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from stadnet_keras.data.sequences import pad_or_trim, sequence_window
from stadnet_keras.clip import video_features
from stadnet_keras.inference.results import static_entry, top_k_entries
from stadnet_keras.input_rules import InputRules
from stadnet_keras.parameters import SEQUENCE_LENGTH
from stadnet_keras.pose.keypoints import PoseSequence
from stadnet_keras.pose.person import DEFAULT_PERSON, check_person

SIDES = ("left", "right")


# --------------------------------------------------------------------------- run loading
@dataclasses.dataclass
class RunArtifacts:
    """What a trained run directory provides to inference."""

    head: object
    static_detector: object
    class_names: list
    static_class_names: tuple
    sequence_length: int
    crop_size: int
    layout: str
    run_dir: Path
    #: the preset's depth estimators; None for a run directory (the caller's, else the shipped ones)
    depth_estimators: object = None


def load_run(run_dir) -> RunArtifacts:
    """Load the head, the static detector and the metadata of a training run or a preset.

    Everything is read through :func:`~stadnet_keras.training.run_directory.open_run`: for
    a run, :class:`~stadnet_keras.training.run_directory.RunDirectory` (the head in its one
    fallback order ``head.keras``, ``checkpoints/best.keras``, ``checkpoints/last.keras``,
    the detector ``static_detector.keras`` else the file ``data.json`` names,
    ``class_names.json`` and the ``layout`` of ``data.json``); for a preset folder or
    ``.zip``, :class:`~stadnet_keras.models.presets.Preset` (its depth estimators too).

    Args:
        run_dir: a directory written by ``stadnet train``, or a preset.

    Returns:
        A :class:`RunArtifacts`.

    Raises:
        ValueError: one line naming the run and the missing piece.
    """
    from stadnet_keras.models.static_detector import static_class_names
    from stadnet_keras.training.run_directory import open_run

    run = open_run(run_dir)
    head = run.load_head()
    detector = run.load_static_detector()
    return RunArtifacts(
        head=head,
        static_detector=detector,
        class_names=run.class_names(head.num_classes),
        static_class_names=tuple(static_class_names(detector)),
        sequence_length=int(head.sequence_length or SEQUENCE_LENGTH),
        crop_size=int(detector.input_shape[1]),
        layout=run.layout(),
        run_dir=run.path,
        depth_estimators=run.depth_estimators(),
    )


def full_model_from_run(artifacts: RunArtifacts):
    """The full StaDNet (images in) built from the run's head and static detector.

    The head is a :class:`~stadnet_keras.models.stadnet.StaDNetHead`, whose config holds
    every constructor argument (widths, ``cell``, ``use_mask``), so nothing is guessed.
    """
    from stadnet_keras.models.stadnet import StaDNet

    return StaDNet.from_head(artifacts.head, artifacts.static_detector, sequence_length=artifacts.sequence_length)


# --------------------------------------------------------------------------- offline
class Recognizer:
    """Dynamic and static gestures of whole clips, end to end from RGB video.

    Args:
        model: the full StaDNet (inputs ``left_hand``, ``right_hand``, ``pose``).
        class_names: dynamic gesture names (index = 0-based label).
        static_class_names: static gesture names of the detector.
        depth_estimators: object with ``.predict(body_ref)``; the shipped estimators by default.
        backend: pose backend name used when no OpenPose JSON is given (``"mediapipe"``).
        layout: 97-d layout of ``x_dyn`` (must match the training data).
        static_detector: the detector alone (for frames outside the ``T``-frame window).
        person: whom to recognise when several people are in view
            (:mod:`stadnet_keras.pose.person`): ``"center"`` (default), ``"largest"``,
            ``"left"``, ``"right"`` or the rank from the image's left, the same for the
            person-locked pose backend and every pose file format; ``None`` = full-frame
            MediaPipe without a choice (``"center"`` for pose files).
        rules: the input rules a clip must pass (:class:`stadnet_keras.input_rules.InputRules`;
            the defaults of ``prepare``).

    Example:
    >>> recognizer = Recognizer.from_run("runs/demo/train")              # doctest: +SKIP
    >>> result = recognizer.predict_video("clip.avi", top_k=3)          # doctest: +SKIP
    >>> result["dynamic"][0]["label"]                                    # doctest: +SKIP
    'wave-fist'
    """

    def __init__(self, model, class_names, static_class_names, depth_estimators=None, backend="mediapipe",
                 layout="paper", static_detector=None, filter_kwargs=None, person=DEFAULT_PERSON, rules=None):
        self.model = model
        self.rules = InputRules() if rules is None else rules
        self.class_names = list(class_names)
        self.static_class_names = tuple(static_class_names)
        if depth_estimators is None:
            from stadnet_keras.depth.estimators import load_depth_estimators

            depth_estimators = load_depth_estimators()
        self.depth_estimators = depth_estimators
        self.backend_name = backend
        self.person = check_person(person)
        self.layout = layout
        self.static_detector = static_detector
        self.filter_kwargs = dict(filter_kwargs or {})
        shape = model.input_shape["left_hand"] if isinstance(model.input_shape, dict) else model.input_shape[0]
        self.sequence_length = int(shape[1])
        self.crop_size = int(shape[2])

    @classmethod
    def from_run(cls, run_dir, backend: str = "mediapipe", depth_estimators=None, person=DEFAULT_PERSON,
                 rules=None) -> "Recognizer":
        """A recognizer from a training run directory or a preset (full model rebuilt from the head); ``person``,
        ``rules`` as above; ``depth_estimators`` default: a preset's own, else the shipped ones."""
        artifacts = load_run(run_dir)
        return cls(
            full_model_from_run(artifacts),
            artifacts.class_names,
            artifacts.static_class_names,
            depth_estimators=artifacts.depth_estimators if depth_estimators is None else depth_estimators,
            backend=backend,
            layout=artifacts.layout,
            static_detector=artifacts.static_detector,
            person=person,
            rules=rules,
        )

    # ------------------------------------------------------------------ pose + features
    def pose(self, video, pose_dir=None, pose_format: str = "auto", backend=None) -> PoseSequence:
        """The person's keypoints: from ``pose_dir`` (any :data:`stadnet_keras.pose.formats.POSE_FORMATS`,
        ``pose_format`` or detected), else from the backend (``backend``: an open one to reuse, e.g. across
        the videos of a batch; else one is opened for this video)."""
        from stadnet_keras.video import video_info

        info = video_info(video)
        if pose_dir is not None:
            from stadnet_keras.pose.formats import read_pose

            return read_pose(pose_dir, format=pose_format, fps=info.fps, width=info.width, height=info.height,
                             person=self.person)
        if backend is not None:
            return backend.extract_video(video)  # resets its tracking first
        from stadnet_keras.pose.backends import get_backend

        with get_backend(self.backend_name, person=self.person) as backend:
            return backend.extract_video(video)

    def features(self, video, pose_dir=None, pose_format: str = "auto", backend=None):
        """:class:`stadnet_keras.clip.VideoFeatures` of a clip, at the model's crop size (``backend`` as in :meth:`pose`);
        a clip that breaks an input rule raises :class:`~stadnet_keras.failures.VideoFailure`."""
        info = self.rules.probe_video(video)
        sequence = self.pose(video, pose_dir, pose_format, backend=backend)
        if len(sequence) == 0:
            raise ValueError(f"{video}: no frames with pose. Received: an empty pose sequence")
        sequence = self.rules.check_pose(sequence.replace(fps=info.fps), video, info.width, info.height)
        return video_features(video, sequence, self.depth_estimators, size=self.crop_size,
                              layout=self.layout, filter_kwargs=self.filter_kwargs)

    # ------------------------------------------------------------------ prediction
    def predict_arrays(self, left, right, pose) -> dict[str, np.ndarray]:
        """Run the full model on one clip's unpadded arrays.

        At batch 1 the model runs as :class:`~stadnet_keras.models.fast_head.FastStaDNet`
        (the detector on the present crops, then the head's hoisted recurrent maths),
        equal to the Keras model within float tolerance; a model it does not support
        falls back to ``model.predict_on_batch`` (logged at debug level).

        Args:
            left: ``(n, S, S, 3)`` uint8 (or ``[0, 1]`` float) left-hand crops.
            right: ``(n, S, S, 3)`` right-hand crops.
            pose: ``(n, 129)`` raw ``x_dyn`` (z-scored inside the model).

        Returns:
            ``{"dynamic": (num_classes,), "static_left": (n, n_static), "static_right":
            (n, n_static)}``; static rows of frames outside the ``T``-frame window come
            from the static detector alone (zeros if it was not given).
        """
        left, right = np.asarray(left), np.asarray(right)
        if not hasattr(self, "_fast_model"):  # built once, on first use
            from stadnet_keras.models.fast_head import FastStaDNet

            self._fast_model = FastStaDNet.from_model(self.model)
        outputs = (self._fast_model or self.model).predict_on_batch(self.clip_inputs(left, right, pose))
        return self.clip_outputs(outputs, 0, left, right)

    def clip_inputs(self, left, right, pose) -> dict[str, np.ndarray]:
        """One clip's model inputs, checked, scaled to ``[0, 1]`` and padded / trimmed to ``T``.

        Args:
            left, right, pose: as in :meth:`predict_arrays`.

        Returns:
            ``{"left_hand": (1, T, S, S, 3), "right_hand": (1, T, S, S, 3), "pose": (1, T, 129)}``
            float32; clips' inputs concatenated on axis 0 make one batch.
        """
        left, right, pose = np.asarray(left), np.asarray(right), np.asarray(pose, np.float32)
        count = pose.shape[0]
        if left.shape[0] != count or right.shape[0] != count or pose.ndim != 2:
            raise ValueError(
                "predict_arrays: left, right and pose must have the same number of frames. "
                f"Received: {left.shape}, {right.shape}, {pose.shape}"
            )
        if left.shape[1:] != (self.crop_size, self.crop_size, 3) or right.shape[1:] != left.shape[1:]:
            raise ValueError(
                f"predict_arrays: crops must be ({self.crop_size}, {self.crop_size}, 3). Received: {left.shape[1:]}, {right.shape[1:]}"
            )
        scale = 255.0 if left.dtype == np.uint8 else 1.0
        return {
            "left_hand": pad_or_trim(left.astype(np.float32) / scale, self.sequence_length)[None],
            "right_hand": pad_or_trim(right.astype(np.float32) / scale, self.sequence_length)[None],
            "pose": pad_or_trim(pose, self.sequence_length)[None],
        }

    def clip_outputs(self, outputs, row: int, left, right, detector=None) -> dict[str, np.ndarray]:
        """Row ``row`` of the full model's batch ``outputs`` as one clip's result of :meth:`predict_arrays`
        (``left`` / ``right``: that clip's unpadded crops, for the frames outside the window, which go through
        ``detector``, by default :attr:`static_detector`)."""
        left, right = np.asarray(left), np.asarray(right)
        detector = self.static_detector if detector is None else detector
        count, scale = left.shape[0], 255.0 if left.dtype == np.uint8 else 1.0
        source, destination, kept = sequence_window(count, self.sequence_length)
        num_static = len(self.static_class_names)
        static = {side: np.zeros((count, num_static), np.float32) for side in SIDES}
        for side, crops in (("left", left), ("right", right)):
            window = np.asarray(outputs[f"static_{side}"])[row, destination : destination + kept]
            static[side][source : source + kept] = window
            outside = np.setdiff1d(np.arange(count), np.arange(source, source + kept))
            if outside.size and detector is not None:
                images = crops[outside].astype(np.float32) / scale
                predicted = np.asarray(detector.predict_on_batch(images)["static_gesture"])
                present = images.reshape(len(outside), -1).any(axis=1)
                static[side][outside] = predicted * present[:, None]
        return {"dynamic": np.asarray(outputs["dynamic_gesture"])[row], "static_left": static["left"], "static_right": static["right"]}

    def predict_video(self, video, pose_dir=None, top_k: int = 5, render=None, pose_format: str = "auto",
                      true_label: str | None = None) -> dict:
        """Recognise the gestures of one clip.

        Args:
            video: any file OpenCV reads (any resolution and frame rate).
            pose_dir: this video's pose: OpenPose JSON folder, MMPose / MediaPipe JSON or
                ``.pose`` file (else the pose backend runs).
            top_k: number of dynamic gestures reported.
            render: path of an overlay video (``.webm`` plays in browsers, ``.mp4``/``.avi``) or a ``.png`` frame to write.
            true_label: the clip's true class name, when known: recorded as ``true_label``
                and ``correct`` (top-1 equals it) and drawn on the overlay next to the prediction.

        Returns:
            A JSON-serialisable dict: ``video``, ``frames``, ``fps``, ``dynamic`` (top-k
            ``{label, index, probability}``), ``static`` (one entry per frame with
            ``left`` / ``right`` ``{label, probability}`` or ``None`` where the hand is
            absent) and ``timing_ms``.
        """
        started = time.perf_counter()
        features = self.features(video, pose_dir, pose_format)
        prepared = time.perf_counter()
        outputs = self.predict_arrays(features.left, features.right, features.x_dyn)
        finished = time.perf_counter()
        timing_ms = {"features": 1000.0 * (prepared - started), "model": 1000.0 * (finished - prepared),
                     "total": 1000.0 * (finished - started)}
        result = self.video_result(video, features, outputs, top_k, timing_ms, true_label)
        if render is not None:
            result["render"] = str(self.render(video, features, result, render))
        return result

    def video_result(self, video, features, outputs, top_k: int, timing_ms: dict, true_label: str | None = None) -> dict:
        """The JSON of :meth:`predict_video` (without ``render``) from a clip's features and :meth:`predict_arrays` outputs."""
        present = features.hand_present.astype(bool)
        static = [
            {
                "frame": frame,
                "left": static_entry(outputs["static_left"][frame], present[frame, 0], self.static_class_names),
                "right": static_entry(outputs["static_right"][frame], present[frame, 1], self.static_class_names),
            }
            for frame in range(features.num_frames)
        ]
        result = {
            "video": str(video),
            "frames": int(features.num_frames),
            "fps": float(features.sequence.fps),
            "dynamic": top_k_entries(outputs["dynamic"], self.class_names, top_k),
            "static": static,
            "timing_ms": dict(timing_ms),
        }
        if true_label is not None:
            result["true_label"] = str(true_label)
            result["correct"] = result["dynamic"][0]["label"] == str(true_label)
        return result

    def render(self, video, features, result: dict, path) -> Path:
        """Write the overlay (skeleton, rotated hand boxes, static labels, dynamic label)."""
        from stadnet_keras.render import render_overlay, save_png, write_overlay_video
        from stadnet_keras.video import iter_frames

        def label(entry):
            return None if entry is None else f"{entry['label']} {entry['probability']:.2f}"

        top = result["dynamic"][0]
        labels = {
            "left": [label(item["left"]) for item in result["static"]],
            "right": [label(item["right"]) for item in result["static"]],
            "dynamic": f"{top['label']} ({top['probability']:.2f})",
        }
        title = Path(str(video)).name
        if result.get("true_label") is not None:  # the true label in the title, the verdict beside the prediction
            title = f"{title}  true: {result['true_label']}"
            labels["dynamic"] = f"predicted {labels['dynamic']}: {'right' if result['correct'] else 'wrong'}"
        frames = list(iter_frames(video, max_frames=features.num_frames))
        overlay = render_overlay(frames, features.sequence, features.boxes, labels=labels, title=title)
        path = Path(path)
        if path.suffix.lower() == ".png":
            return save_png(path, overlay[len(overlay) // 2])
        return write_overlay_video(path, overlay, features.sequence.fps)

