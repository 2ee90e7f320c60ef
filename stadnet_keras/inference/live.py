"""Live recognition: per-frame static gestures and spotted dynamic gestures from a stream.

The per-frame path, for each frame that comes in (:meth:`StreamRecognizer.push`):

1. keypoints: given by the caller (OpenPose JSON, tests) or from the pose backend's
   streaming ``process_frame`` (MediaPipe Holistic in video mode);
2. the skeleton filter in its streaming form (:class:`stadnet_keras.pose.filter.PoseStreamFilter`):
   one raw frame in, the filtered frame ``(K - 1) / 2`` frames back out, identical to the
   offline ``filter_pose`` on the same keypoints;
3. for that filtered frame: reference frame (1080 rows), one depth call (``f_n``, ``f_l``,
   ``f_r`` on one frame), hand centres, box sides, forearm angles, the two oriented crops,
   and **one static-detector call on a batch of two crops** (left, right): its embeddings
   and static probabilities go to a ring buffer together with the frame's upper-body
   joints and Neck depth. An absent hand (or an all-zero crop) gets a zero embedding and
   no static label, as ``stadnet embed`` does;
4. the motion energy of the scale-normalised skeleton between this frame and the
   previous one (:func:`stadnet_keras.spotting.motion_energy`) feeds the
   :class:`~stadnet_keras.spotting.MotionSpotter`;
5. **incremental recurrent state**: from the frame a candidate segment starts,
   each frame advances the head's recurrent layers by one step
   (:meth:`stadnet_keras.models.fast_head.FastHead.step`, the head's own weights); when
   the spotter closes the segment, its class comes from the state at its end
   (:meth:`~stadnet_keras.models.fast_head.FastHead.classify`): a :class:`GestureEvent`,
   with no window re-run. ``x_dyn`` is the segment's alone, as for an isolated clip
   (``dynamic_features`` with edge replication at the segment's ends, see
   :class:`StreamRecognizer` for how the stream waits for the two frames a row needs).

A new frame therefore costs two CNN passes (one batch of two) and, inside a candidate
segment, one recurrent step; a closed gesture costs at most two more steps and the
classifier. A head :class:`~stadnet_keras.models.fast_head.FastHead` does not reproduce
(an unknown layer, a wrapper object), or ``incremental=False``, falls back to the old
path: the segment padded / trimmed to ``T`` and re-run through the Keras head.

**Depth in a stream.** Offline, a frame whose joints do not allow a depth estimate takes
the estimate of the *nearest* valid frame, which may lie in the future. A stream cannot
look ahead, so here such a frame takes the last valid estimate (and the estimators' own
single-frame fallback before the first one). Where every frame is valid, streaming and
offline depths are identical.

**Latency.** :meth:`StreamRecognizer.latency_summary` gives the per-frame processing time
(pose backend included when it runs), its parts (pose, CNN, ``step_ms``: the recurrent
steps of a frame inside a candidate segment), the head time per gesture (``head_ms``: the
closing steps and the classifier, or the window re-run on the fallback path), and the
end-of-gesture-to-report delay: ``delay_frames`` (frames that arrived after the
gesture's last frame before it was reported: the filter delay ``(K - 1) / 2`` plus the
spotter's ``stop_frames``), ``delay_ms`` (those frames at the stream's frame rate plus the
compute time of the reporting frame: the delay of a live camera when processing keeps up)
and ``wall_delay_ms`` (measured wall time between the arrival of the gesture's last frame
and the report; for a file processed faster than real time it is smaller than live).

Exposed through :mod:`stadnet_keras.inference` and ``stadnet stream``.

Example:
>>> recognizer = StreamRecognizer.from_run("runs/demo/train", fps=10, frame_height=240)  # doctest: +SKIP
>>> for rgb in frames:                                                                   # doctest: +SKIP
...     results, events = recognizer.push(rgb)
...     for event in events:
...         print(event.start, event.end, event.label, round(event.score, 2))
>>> recognizer.finish(); recognizer.latency_summary()["frame_ms"]["median"]             # doctest: +SKIP
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import logging
import time
from typing import Iterable, Iterator

import numpy as np

from stadnet_keras.data.sequences import pad_or_trim
from stadnet_keras.hands import (
    DEFAULT_DEPTH, REFERENCE_HEIGHT, SIDES, box_sides, crop_hands, hand_locations,
)
from stadnet_keras.inference.results import FrameResult, GestureEvent, static_entry, top_k_entries
from stadnet_keras.meters import stats_line, timing_stats
from stadnet_keras.pose.descriptors import dynamic_features, normalise_joints, upper_body
from stadnet_keras.pose.filter import PoseStreamFilter
from stadnet_keras.spotting import MotionSpotter, Segment, SpottingConfig, motion_energy

_DEPTH_KEYS = ("neck", "left", "right")
#: frames on each side a row of ``x_dyn`` reads (accelerations use ``k ± 2``)
_FEATURE_REACH = 2
logger = logging.getLogger(__name__)


def scale_spotting(config: SpottingConfig, fps: float, reference_fps: float = 10.0) -> SpottingConfig:
    """A :class:`SpottingConfig` given for ``reference_fps`` converted to a stream at ``fps``.

    Frame counts (``start_frames``, ``stop_frames``, ``min_length``, ``max_length``) keep
    their duration in seconds (rounded, at least 1); the EMA factor keeps its time
    constant, ``1 - (1 - a) ** (reference_fps / fps)``. Energy thresholds are in px/s and
    stay as they are. Within 5 % of ``reference_fps`` (IsoGD's 9.8-10.3 fps) the config is
    returned unchanged.

    Example:
    >>> scale_spotting(SpottingConfig(stop_frames=4, smoothing=0.5), 30.0).stop_frames
    12
    """
    if not (np.isfinite(fps) and fps > 0 and reference_fps > 0):
        raise ValueError(f"scale_spotting: fps and reference_fps must be positive. Received: {fps}, {reference_fps}")
    factor = float(fps) / float(reference_fps)
    if abs(factor - 1.0) <= 0.05:
        return config

    def frames(value):
        return max(1, int(round(value * factor)))

    min_length = frames(config.min_length)
    return dataclasses.replace(
        config,
        start_frames=frames(config.start_frames),
        stop_frames=frames(config.stop_frames),
        min_length=min_length,
        max_length=max(min_length, frames(config.max_length)),
        smoothing=float(min(1.0, 1.0 - (1.0 - config.smoothing) ** (1.0 / factor))),
    )


#: The inputs of a StaDNet head; Keras lists the inputs of a model built from a dict in this (sorted) order.
HEAD_INPUTS = ("left_embedding", "pose", "right_embedding")


def head_input_shapes(head) -> dict[str, tuple]:
    """``{input name: per-sample shape}`` of a head, from ``head.inputs`` (names and shapes).

    A model built from a dict of inputs reports ``input_shape`` as a list in Keras 3, so
    the names come from the input tensors; an object without ``inputs`` (a wrapper)
    may give ``input_shape`` as a dict, or as the list of the three shapes in the order
    of :data:`HEAD_INPUTS`.

    Args:
        head: a StaDNet head (inputs ``left_embedding``, ``right_embedding``, ``pose``).

    Returns:
        e.g. ``{"left_embedding": (40, 1024), "pose": (40, 129), "right_embedding": (40, 1024)}``.

    Raises:
        ValueError: the head has no input named ``pose``.

    Example:
    >>> head_input_shapes(build_stadnet_head(249))["pose"]  # doctest: +SKIP
    (40, 129)
    """
    tensors = getattr(head, "inputs", None)
    if tensors:
        shapes = {str(tensor.name).split(":")[0]: tuple(tensor.shape[1:]) for tensor in tensors}
    else:
        given = getattr(head, "input_shape", None)
        if isinstance(given, dict):
            shapes = {str(name): tuple(shape[1:]) for name, shape in given.items()}
        elif isinstance(given, (list, tuple)) and len(given) == len(HEAD_INPUTS) and all(
                isinstance(shape, (list, tuple)) for shape in given):
            shapes = {name: tuple(shape[1:]) for name, shape in zip(HEAD_INPUTS, given)}
        else:
            shapes = {}
    if "pose" not in shapes:
        raise ValueError(f"StreamRecognizer: the head needs inputs named {', '.join(HEAD_INPUTS)}. "
                         f"Received: {sorted(shapes) or getattr(head, 'input_shape', None)}")
    return shapes


class StreamRecognizer:
    """Online recognition: per-frame static gestures and spotted dynamic gestures.

    Each call to :meth:`push` takes one RGB frame (and optionally its keypoints); the
    skeleton filter delays the output by ``(K - 1) / 2`` frames. For each filtered frame
    the static detector runs once on both hand crops (one batch of two) and the
    embeddings, joints and Neck depth go to a ring buffer of ``buffer_frames`` frames.

    **Incremental classification** (``incremental=True``, the default when
    :class:`~stadnet_keras.models.fast_head.FastHead` supports the head). The spotter
    knows a segment's start ``s`` ``start_frames - 1`` frames after it; from then on each
    frame ``f`` advances the recurrent state by frame ``f - 2`` (row ``k`` of ``x_dyn``
    reads frames ``k - 2 … k + 2``, clipped at ``s``), from the buffered embeddings and
    joints. The spotter closes a segment ``s … e`` ``stop_frames`` frames after ``e``, so
    the state is carried tentatively past ``e``; the states of the last
    ``stop_frames + 3`` frames are kept, and at the close the stream takes the state
    after frame ``e - 2`` and steps frames ``e - 1``, ``e`` with rows computed over
    ``s … e`` (edges replicated at ``e``). The class is ``classify`` of that state.

    *What is classified*: the segment's own frames, not
    padded: frames ``s … min(e, s + T - 1)`` (a segment longer than ``T`` is classified
    on its first ``T`` frames; the steps stop there). The offline path
    (:meth:`segment_inputs`, the fallback) pads / trims symmetrically to ``T``, whose
    leading padding and centred trim depend on the segment's length, unknown until its
    end, so no step-by-step form can reproduce it. The streaming result equals the head
    run on exactly these frames (:meth:`segment_frames`), and, for a head built with
    ``use_mask=True`` and a segment of at most ``T`` frames, also the padded offline input
    (masked padding leaves the state unchanged). A head without mask saw zero padding
    in training; its streaming input has none.

    :meth:`push` keeps its signature (``keypoints`` given = the pose stage done
    elsewhere, e.g. in another thread), as do :meth:`finish` and :meth:`run`.

    Args:
        head: StaDNet head (inputs ``left_embedding``, ``right_embedding``, ``pose``).
        static_detector: static detector (outputs ``embedding``, ``static_gesture``).
        class_names: dynamic class names.
        static_class_names: static class names.
        depth_estimators: object with ``.predict(body_ref (T, 25, 3))`` (``return_valid``
            is used when it accepts it).
        fps: frame rate of the stream (velocities and the spotter's energy use it).
        frame_height: rows of the incoming frames.
        spotting: a :class:`stadnet_keras.spotting.SpottingConfig` (defaults if None).
        backend: a pose backend with ``process_frame(rgb, index)`` (e.g. MediaPipe), used
            when :meth:`push` gets no keypoints.
        layout: 97-d layout of ``x_dyn`` (that of the training data).
        top_k: dynamic gestures listed per event.
        filter_kwargs: skeleton-filter parameters (``window``, ``max_replacements``, …).
        keep_images: keep each frame's RGB image in its :class:`FrameResult` (for rendering).
        incremental: classify from the carried recurrent state (above); False, or a head
            ``FastHead`` does not support (logged at debug level), re-runs each segment's
            padded window through the Keras head.

    Example:
    >>> recognizer = StreamRecognizer.from_run("RUN", fps=10, frame_height=240, backend=None)  # doctest: +SKIP
    >>> results, events = recognizer.push(rgb, keypoints={"body": b, "hand_left": l, "hand_right": r})  # doctest: +SKIP
    """

    def __init__(self, head, static_detector, class_names, static_class_names, depth_estimators, fps: float,
                 frame_height: int, spotting: SpottingConfig | None = None, backend=None, layout: str = "paper",
                 top_k: int = 5, filter_kwargs=None, keep_images: bool = True, incremental: bool = True):
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"StreamRecognizer: `fps` must be a positive number. Received: fps={fps!r}")
        if int(frame_height) < 1:
            raise ValueError(f"StreamRecognizer: `frame_height` must be a positive number of rows. Received: {frame_height!r}")
        self.head = head
        self.static_detector = static_detector
        self.class_names = list(class_names)
        self.static_class_names = tuple(static_class_names)
        self.depth_estimators = depth_estimators
        self.fps = float(fps)
        self.frame_height = int(frame_height)
        self.spotting = spotting or SpottingConfig()
        self.backend = backend
        self.layout = layout
        self.top_k = int(top_k)
        self.keep_images = bool(keep_images)
        self.crop_size = int(static_detector.input_shape[1])
        self.sequence_length = int(head_input_shapes(head)["pose"][0])
        self.filter_kwargs = dict(filter_kwargs or {})
        self.filter = PoseStreamFilter(**self.filter_kwargs)
        self.spotter = MotionSpotter(self.spotting)
        self.buffer_frames = int(self.spotting.max_length) + int(self.spotting.stop_frames) + 8
        self._reference_scale = np.float32(REFERENCE_HEIGHT / self.frame_height)
        self.fast_head = None
        if incremental:
            from stadnet_keras.models.fast_head import FastHead

            # NumPy, one BLAS thread: no tracing, and robust when the pose stage holds the other core
            # (benchmarks/bench_head.py: 2 BLAS threads are slower on a loaded 2-core machine)
            self.fast_head = FastHead.from_head(head, backend="numpy", threads=1)
            if self.fast_head is None:
                logger.debug("StreamRecognizer: the head is re-run per segment (no incremental state)")
        self.reset()

    @property
    def incremental(self) -> bool:
        """Whether segments are classified from the carried recurrent state (else re-run)."""
        return self.fast_head is not None

    @classmethod
    def from_run(cls, run_dir, fps: float, frame_height: int, spotting=None, backend="mediapipe",
                 depth_estimators=None, top_k: int = 5, filter_kwargs=None, keep_images: bool = True,
                 warm_up: bool = True, person="center", incremental: bool = True) -> "StreamRecognizer":
        """A recognizer from a training run directory (``head.keras``, ``static_detector.keras``, …) or a preset.

        Args:
            run_dir: the run directory.
            fps: frame rate of the stream.
            frame_height: rows of the frames.
            spotting: a :class:`SpottingConfig`.
            backend: a pose backend name (``"mediapipe"``), a backend object, or ``None``
                (keypoints always given to :meth:`push`).
            depth_estimators: depth estimators (default: a preset's own, else the shipped ones).
            top_k: dynamic gestures listed per event.
            filter_kwargs: skeleton-filter parameters.
            keep_images: keep frames in the results (rendering).
            warm_up: run both models once on zeros first (:meth:`warm_up`).
            person: with a backend name, whom it follows (``"center"``, ``"largest"``,
                ``"left"``, ``"right"``, the rank from the image's left, ``None`` = full frame).
            incremental: as in the constructor.
        """
        from stadnet_keras.inference.offline import load_run

        artifacts = load_run(run_dir)
        depth_estimators = artifacts.depth_estimators if depth_estimators is None else depth_estimators
        if depth_estimators is None:
            from stadnet_keras.depth.estimators import load_depth_estimators

            depth_estimators = load_depth_estimators()
        if isinstance(backend, str):
            from stadnet_keras.pose.backends import get_backend

            backend = get_backend(backend, person=person)
        recognizer = cls(artifacts.head, artifacts.static_detector, artifacts.class_names,
                         artifacts.static_class_names, depth_estimators, fps, frame_height, spotting=spotting,
                         backend=backend, layout=artifacts.layout, top_k=top_k, filter_kwargs=filter_kwargs,
                         keep_images=keep_images, incremental=incremental)
        return recognizer.warm_up() if warm_up else recognizer

    def warm_up(self) -> "StreamRecognizer":
        """Trace the static detector and the head before the first frame; returns ``self``.

        Each model runs once on zeros of exactly the shapes and dtype :meth:`push` gives
        it (a batch of two crops; with incremental state, one recurrent step and the
        classifier of the fast head; else one segment of ``T`` frames for every named head
        input, :func:`head_input_shapes`), so neither the first frame nor the first gesture
        pays for graph tracing (1.0-1.6 s for a 3 x 1024 Keras head).

        Example:
        >>> recognizer = StreamRecognizer(head, detector, names, static_names, depth, fps=10, frame_height=240)  # doctest: +SKIP
        >>> recognizer.warm_up().push(rgb, keypoints)                                                            # doctest: +SKIP
        """
        self.static_detector.predict_on_batch(np.zeros((2, self.crop_size, self.crop_size, 3), np.float32))
        if self.fast_head is not None:
            self.fast_head.warm_up(self.sequence_length)
            return self
        inputs = {name: np.zeros((1,) + tuple(self.sequence_length if size is None else int(size) for size in shape),
                                 np.float32)
                  for name, shape in head_input_shapes(self.head).items()}
        self.head.predict_on_batch(inputs)
        return self

    @property
    def frames_out(self) -> int:
        """Filtered frames produced so far (frames ``0 … frames_out - 1`` are in the results)."""
        return int(self._filtered)

    @property
    def delay(self) -> int:
        """Frames the skeleton filter holds back, ``(K - 1) / 2``."""
        return int(self.filter.delay)

    def reset(self) -> None:
        """Forget the stream (filter, spotter, buffers, timings, events)."""
        self.filter.reset()
        self.spotter.reset()
        self._raw = collections.deque()  # RGB frames the filter still holds
        self._arrivals = collections.deque(maxlen=self.buffer_frames + 16)  # (frame, arrival time)
        self._buffer = collections.deque(maxlen=self.buffer_frames)
        self._pushed = 0
        self._filtered = 0
        self._previous_joints = None
        self._last_depth = {}
        self.frame_times_ms: list[float] = []
        self.pose_times_ms: list[float] = []
        self.cnn_times_ms: list[float] = []
        self.head_times_ms: list[float] = []
        self.step_times_ms: list[float] = []
        self.cnn_batch_sizes: list[int] = []
        self.events: list[GestureEvent] = []
        self._open = None  # the candidate segment's carried state (incremental path)
        self._closed = {}  # (start, end) -> (probabilities, ms) of segments closed inside _frame

    # ------------------------------------------------------------------ per frame
    def push(self, rgb: np.ndarray, keypoints: dict | None = None) -> tuple[list[FrameResult], list[GestureEvent]]:
        """Process the next frame.

        Args:
            rgb: ``(H, W, 3)`` uint8 RGB frame with ``H = frame_height``.
            keypoints: ``{"body" (25, 3), "hand_left" (21, 3), "hand_right" (21, 3)}`` of this
                frame in its pixels (e.g. from OpenPose); ``None`` runs the pose backend.

        Returns:
            ``(frames, events)``: the filtered frames that came out (0 or 1 while
            streaming) and the gestures that closed.
        """
        started = time.perf_counter()
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.shape[0] != self.frame_height:
            raise ValueError(
                f"frame {self._pushed}: expected a ({self.frame_height}, W, 3) uint8 RGB frame. "
                f"Received: {rgb.shape} {rgb.dtype}"
            )
        if keypoints is None:
            if self.backend is None:
                raise ValueError(f"frame {self._pushed}: no keypoints given and no pose backend. Received: keypoints=None")
            keypoints = self.backend.process_frame(rgb, self._pushed)
            self.pose_times_ms.append(1000.0 * (time.perf_counter() - started))
        missing = {"body", "hand_left", "hand_right"} - set(keypoints)
        if missing:
            raise ValueError(f"frame {self._pushed}: keypoints need 'body', 'hand_left', 'hand_right'. Received: missing {sorted(missing)}")
        seen = [bool(np.any(np.asarray(keypoints[f"hand_{side}"])[:, 2] > 0)) for side in SIDES]
        self._raw.append((rgb, seen))  # with the hands the hand model saw (else the filter holds them)
        self._arrivals.append((self._pushed, started))
        self._pushed += 1
        output = self.filter.push(keypoints["body"], keypoints["hand_left"], keypoints["hand_right"],
                                  keypoints.get("pose_hand_left"), keypoints.get("pose_hand_right"))
        return self._process([] if output is None else [output], started)

    def finish(self) -> tuple[list[FrameResult], list[GestureEvent]]:
        """End of stream: flush the filter, close an open gesture, and reset the filter."""
        started = time.perf_counter()
        frames, events = self._process(self.filter.flush(), started)
        for segment in self.spotter.flush():
            events.append(self._classify(segment, started))
        return frames, events

    def _process(self, outputs, started: float) -> tuple[list[FrameResult], list[GestureEvent]]:
        frames, closed = [], []
        for body, hand_left, hand_right, *pose_hands in outputs:
            frame_result, segments = self._frame(*self._raw.popleft(), body, hand_left, hand_right, *pose_hands)
            frames.append(frame_result)
            closed += segments
        events = [self._classify(segment, started) for segment in closed]
        elapsed = 1000.0 * (time.perf_counter() - started)
        if outputs:
            self.frame_times_ms.append(elapsed)
            for frame_result in frames:
                frame_result.processing_ms = elapsed
        return frames, events

    def _depth(self, body_ref: np.ndarray) -> dict[str, float]:
        """One frame's Neck / hand depths, invalid estimates replaced by the last valid ones."""
        try:
            predicted = self.depth_estimators.predict(body_ref[None], return_valid=True)
        except TypeError:  # an estimator object without `return_valid`
            predicted = self.depth_estimators.predict(body_ref[None])
        depth = {}
        for key in _DEPTH_KEYS:
            value = float(np.asarray(predicted[key], np.float32).reshape(-1)[0])
            valid = bool(np.asarray(predicted.get(f"{key}_valid", [True])).reshape(-1)[0]) and np.isfinite(value) and value > 0
            if valid:
                self._last_depth[key] = value
            elif key in self._last_depth:
                value = self._last_depth[key]
            depth[key] = value if np.isfinite(value) and value > 0 else DEFAULT_DEPTH
        return depth

    def _frame(self, rgb, seen, body, hand_left, hand_right, pose_hand_left=None, pose_hand_right=None):
        scale = self._reference_scale
        body_ref = np.asarray(body, np.float32).copy()
        body_ref[:, :2] *= scale
        hands_ref, pose_hands_ref = {}, {}
        for side, hand, pose_hand in (("left", hand_left, pose_hand_left), ("right", hand_right, pose_hand_right)):
            hands_ref[side] = np.asarray(hand, np.float32).copy()
            hands_ref[side][:, :2] *= scale
            pose_hands_ref[side] = None if pose_hand is None else np.asarray(pose_hand, np.float32).copy()
            if pose_hand is not None:
                pose_hands_ref[side][:, :2] *= scale
        depth = self._depth(body_ref)
        crops, present, boxes = [], [], np.zeros((2, 4), np.float32)
        for column, side in enumerate(SIDES):
            pose_hand = None if pose_hands_ref[side] is None else pose_hands_ref[side][None]
            # the same order of preference as clip.video_features (hands.hand_locations)
            located = hand_locations(body_ref[None], hands_ref[side][None], side, pose_hand=pose_hand,
                                     hand_held=[not seen[column]])
            centres, here, angles = located["centres"], located["present"], located["angles"]
            sides = box_sides(np.asarray([depth[side]]))
            crop = crop_hands([rgb], centres, sides, angles, here, self.frame_height, self.crop_size)[0]
            crops.append(crop)
            present.append(bool(here[0]) and bool(crop.any()))
            if here[0]:
                boxes[column] = [*(centres[0] / scale), sides[0] / scale, angles[0]]
        images = np.stack(crops).astype(np.float32) / 255.0
        cnn_started = time.perf_counter()
        detected = self.static_detector.predict_on_batch(images)  # the frame's two CNN passes
        self.cnn_times_ms.append(1000.0 * (time.perf_counter() - cnn_started))
        self.cnn_batch_sizes.append(int(images.shape[0]))
        mask = np.asarray(present, np.float32)[:, None]
        embeddings = np.asarray(detected["embedding"], np.float32) * mask
        static = np.asarray(detected["static_gesture"], np.float32) * mask

        xy, joints_present = upper_body(body_ref[None])
        neck = np.asarray([depth["neck"]], np.float32)
        normalised = normalise_joints(xy, joints_present, neck)[0]
        if self._previous_joints is None:
            energy = 0.0
        else:
            previous, previous_present = self._previous_joints
            energy = float(motion_energy(np.stack([previous, normalised]),
                                         np.stack([previous_present, joints_present[0]]), self.fps)[1])
        self._previous_joints = (normalised, joints_present[0])
        index = self._filtered
        self._filtered += 1
        self._buffer.append({"frame": index, "xy": xy[0], "present": joints_present[0], "neck": float(neck[0]),
                             "embedding": embeddings, "static": static, "crops_present": np.asarray(present)})
        closed = self.spotter.push(energy)
        if self.fast_head is not None:
            for segment in closed:  # classified now: finish() may process several frames before reporting
                self._closed[(segment.start, segment.end)] = self._close_state(segment)
            self._advance()
        result = FrameResult(
            frame=index,
            left=static_entry(static[0], present[0], self.static_class_names),
            right=static_entry(static[1], present[1], self.static_class_names),
            energy=energy,
            in_gesture=self.spotter.in_gesture,
            boxes=boxes,
            keypoints={"body": np.asarray(body, np.float32), "hand_left": np.asarray(hand_left, np.float32),
                       "hand_right": np.asarray(hand_right, np.float32)},
            image=rgb if self.keep_images else None,
            processing_ms=0.0,
        )
        return result, closed

    # ------------------------------------------------------------------ incremental state
    def _advance(self) -> None:
        """Step the candidate segment's state through every frame whose ``x_dyn`` row is known."""
        spotter, fast = self.spotter, self.fast_head
        if not spotter.in_gesture:
            self._open = None
            return
        start = int(spotter.start)
        if self._open is None or self._open["start"] != start:
            self._open = {"start": start, "stepped": start - 1, "states": {start - 1: fast.initial_state()}}
        opened = self._open
        last = min(self._filtered - 1 - _FEATURE_REACH, start + self.sequence_length - 1)
        if last <= opened["stepped"]:
            return
        step_started = time.perf_counter()
        for frame in range(opened["stepped"] + 1, last + 1):
            self._step_frames(opened, frame, frame, frame + _FEATURE_REACH)
        self.step_times_ms.append(1000.0 * (time.perf_counter() - step_started))
        keep = opened["stepped"] - int(self.spotting.stop_frames) - _FEATURE_REACH - 1
        for frame in [frame for frame in opened["states"] if frame < keep]:
            del opened["states"][frame]

    def _step_frames(self, opened: dict, first: int, last: int, end: int) -> None:
        """Advance ``opened`` through frames ``first … last`` with ``x_dyn`` rows computed over ``start … end``."""
        start = opened["start"]
        low, high = max(start, first - _FEATURE_REACH), min(end, last + _FEATURE_REACH)
        pose, embeddings = self._frame_features(low, high)
        state = opened["states"][first - 1]
        for frame in range(first, last + 1):
            row = frame - low
            state = self.fast_head.step(state, embeddings[row, 0], embeddings[row, 1], pose[row])
            opened["states"][frame] = state
        opened["stepped"] = last

    def _close_state(self, segment: Segment):
        """``(probabilities, ms)`` of a closing segment from its carried state, or None (not carried)."""
        opened = self._open
        if self.fast_head is None or opened is None or opened["start"] != segment.start:
            return None
        started = time.perf_counter()
        last = min(segment.end, segment.start + self.sequence_length - 1)
        known = min(opened["stepped"], segment.end - _FEATURE_REACH, last)
        if known not in opened["states"]:
            return None
        if last > known:  # the rows that read past the segment's end, recomputed with its edge replicated
            self._step_frames(opened, known + 1, last, segment.end)
        probabilities = self.fast_head.classify(opened["states"][last])[0]
        return probabilities, 1000.0 * (time.perf_counter() - started)

    # ------------------------------------------------------------------ segments
    def _frame_features(self, first: int, last: int) -> tuple[np.ndarray, np.ndarray]:
        """``x_dyn`` ``(n, 129)`` over buffered frames ``first … last`` alone, and their embeddings ``(n, 2, E)``."""
        oldest = self._buffer[0]["frame"] if self._buffer else None
        entries = [] if oldest is None else list(itertools.islice(self._buffer, max(first - oldest, 0), last - oldest + 1))
        if first > last or len(entries) != last - first + 1 or entries[0]["frame"] != first:
            raise ValueError(
                f"segment {first}-{last} is not (entirely) in the ring buffer of {self.buffer_frames} "
                f"frames (oldest frame {oldest}, newest {self._filtered - 1}). Received: {Segment(first, last)}"
            )
        xy = np.stack([entry["xy"] for entry in entries])
        present = np.stack([entry["present"] for entry in entries])
        neck = np.asarray([entry["neck"] for entry in entries], np.float32)
        pose = np.asarray(dynamic_features(xy, present, neck, self.fps, layout=self.layout), np.float32)
        return pose, np.stack([entry["embedding"] for entry in entries])

    def segment_frames(self, segment: Segment) -> dict[str, np.ndarray]:
        """The unpadded head inputs the incremental path classifies for ``segment``.

        ``x_dyn`` over the segment's frames alone, then its first ``min(length, T)`` frames
        (see the class docstring).

        Returns:
            ``{"left_embedding" (1, n, E), "right_embedding" (1, n, E), "pose" (1, n, 129)}``
            float32, ``n = min(segment.length, T)``.
        """
        if segment.length < 1:
            raise ValueError(f"segment_frames: a segment needs start <= end. Received: {segment}")
        pose, embeddings = self._frame_features(segment.start, segment.end)
        count = min(segment.length, self.sequence_length)
        return {"left_embedding": embeddings[None, :count, 0], "right_embedding": embeddings[None, :count, 1],
                "pose": pose[None, :count]}

    def segment_inputs(self, segment: Segment) -> dict[str, np.ndarray]:
        """The head's inputs for a segment of buffered frames (what :meth:`push` classifies).

        ``x_dyn`` is ``dynamic_features`` over the segment's frames alone (as for an
        isolated clip), then ``x_dyn`` and both embedding sequences are padded / trimmed
        symmetrically to ``T``.

        Returns:
            ``{"left_embedding" (1, T, E), "right_embedding" (1, T, E), "pose" (1, T, 129)}`` float32.
        """
        if segment.length < 1:
            raise ValueError(f"segment_inputs: a segment needs start <= end. Received: {segment}")
        pose, embeddings = self._frame_features(segment.start, segment.end)
        return {
            "left_embedding": pad_or_trim(embeddings[:, 0], self.sequence_length)[None],
            "right_embedding": pad_or_trim(embeddings[:, 1], self.sequence_length)[None],
            "pose": pad_or_trim(pose, self.sequence_length)[None],
        }

    def _classify(self, segment: Segment, started: float) -> GestureEvent:
        carried = self._closed.pop((segment.start, segment.end), None) or self._close_state(segment)
        if carried is None:  # no carried state: the window re-run through the Keras head
            head_started = time.perf_counter()
            probabilities = np.asarray(self.head.predict_on_batch(self.segment_inputs(segment)))[0]
            head_ms = 1000.0 * (time.perf_counter() - head_started)
        else:
            probabilities, head_ms = carried
        finished = time.perf_counter()
        self.head_times_ms.append(head_ms)
        ranked = top_k_entries(probabilities, self.class_names, self.top_k)
        reported_at = self._pushed - 1
        delay_frames = reported_at - segment.end
        arrival = next((moment for frame, moment in self._arrivals if frame == segment.end), started)
        event = GestureEvent(
            start=int(segment.start),
            end=int(segment.end),
            label=ranked[0]["label"],
            index=int(ranked[0]["index"]),
            score=float(ranked[0]["probability"]),
            top_k=ranked,
            reported_at=int(reported_at),
            delay_frames=int(delay_frames),
            delay_ms=1000.0 * delay_frames / self.fps + 1000.0 * (finished - started),
            wall_delay_ms=1000.0 * (finished - arrival),
        )
        self.events.append(event)
        return event

    # ------------------------------------------------------------------ reports
    def latency_summary(self) -> dict:
        """Median / p95 / mean (ms) of the per-frame time and its parts, and of the report delay."""
        return {
            "fps": self.fps,
            "frames": int(self._filtered),
            "gestures": len(self.events),
            "frame_ms": timing_stats(self.frame_times_ms),
            "pose_ms": timing_stats(self.pose_times_ms),
            "cnn_ms": timing_stats(self.cnn_times_ms),
            "head_ms": timing_stats(self.head_times_ms),
            "step_ms": timing_stats(self.step_times_ms),
            "report_delay_frames": timing_stats([event.delay_frames for event in self.events]),
            "report_delay_ms": timing_stats([event.delay_ms for event in self.events]),
            "wall_delay_ms": timing_stats([event.wall_delay_ms for event in self.events]),
        }

    def format_latency(self) -> str:
        """The latency summary as a few human-readable lines."""
        summary = self.latency_summary()

        def line(name, key, unit="ms"):
            return stats_line(name, summary[key], unit)

        return "\n".join([
            f"latency: {summary['frames']} frames at {summary['fps']:g} fps, {summary['gestures']} gestures",
            line("per frame (total)", "frame_ms"),
            line("  pose backend", "pose_ms"),
            line("  static detector (x2)", "cnn_ms"),
            line("  recurrent step", "step_ms"),
            line("head per gesture", "head_ms"),
            line("end-of-gesture->report", "report_delay_ms"),
            line("  in frames", "report_delay_frames", "fr"),
            line("  measured wall time", "wall_delay_ms"),
        ])

    def run(self, frames: Iterable[np.ndarray], keypoints: Iterable[dict] | None = None) -> Iterator[dict]:
        """Process a whole stream; yields JSON-serialisable ``frame`` and ``gesture`` records."""
        keypoint_iterator = iter(keypoints) if keypoints is not None else None
        for rgb in frames:
            person = next(keypoint_iterator, None) if keypoint_iterator is not None else None
            if keypoint_iterator is not None and person is None:
                break  # keypoints ran out before the frames
            results, events = self.push(rgb, person)
            yield from self._records(results, events)
        results, events = self.finish()
        yield from self._records(results, events)

    @staticmethod
    def _records(results, events):
        for result in results:
            yield result.to_json()
        for event in events:
            yield event.to_json()


__all__ = ["FrameResult", "GestureEvent", "StreamRecognizer", "head_input_shapes", "scale_spotting"]
