"""Pose backends: what one must do (:class:`PoseBackend`), the registered ones (:data:`BACKENDS`), and :func:`get_backend`.

A backend turns RGB images into people in the same conventions as real OpenPose output
(:mod:`stadnet_keras.pose.keypoints`: BODY_25 body, the person's own left and right
21-point hands, pixel coordinates of the image, ``(0, 0, 0)`` for a missing point), so
either can feed the rest of the pipeline. It does two things:

- ``track(image)``: the one person it follows in an image of a video (frames in temporal
  order, so a video-mode model may keep its state between calls; ``reset()`` forgets it);
- ``detect(image)``: the person it finds first in a still image (no state), with an
  ``outline`` of points whose box bounds that person, or ``None``.

Whom to follow when several people are in view is not the backend's business:
:func:`get_backend` wraps every backend in a
:class:`~stadnet_keras.pose.person_lock.PersonLock`, which finds everyone with
``detect`` (blanking each person found and looking again), chooses one by the
``person`` rule (:mod:`stadnet_keras.pose.person`) and runs ``track`` on a region around
them; it also turns frames and videos into a
:class:`~stadnet_keras.pose.keypoints.PoseSequence`. A second backend written to this
protocol and registered in :data:`BACKENDS` gets all of that, ``stadnet extract-pose
--backend NAME`` and ``prepare.backend`` for free.

==============  ==========================================================  =================================
name            backend                                                     module
==============  ==========================================================  =================================
``mediapipe``   MediaPipe Holistic (video mode) + MediaPipe Pose (still)    :mod:`.mediapipe_holistic`
==============  ==========================================================  =================================

No Keras import in this module; a backend's own module is imported only when it is built.

Example:
>>> with get_backend("mediapipe", person="left") as extractor:  # doctest: +SKIP
...     sequence = extractor.extract_video("clip.mp4")
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from stadnet_keras.pose.person import DEFAULT_PERSON
from stadnet_keras.registry import Registry


@runtime_checkable
class PoseBackend(Protocol):
    """What a pose backend does (see the module docstring); images are ``(H, W, 3)`` uint8 RGB
    (:func:`~stadnet_keras.pose.keypoints.check_frame`).

    A person dict maps each field of :data:`~stadnet_keras.pose.keypoints.KEYPOINT_FIELDS`
    (``"body"`` ``(25, 3)``, ``"hand_left"`` / ``"hand_right"`` ``(21, 3)``,
    ``"pose_hand_left"`` / ``"pose_hand_right"`` ``(4, 3)``) to float32 ``(x, y,
    confidence)`` in pixels of the image; a backend without some field leaves it all
    missing.
    """

    #: the name it is registered under
    name: str

    def track(self, image: np.ndarray) -> dict[str, np.ndarray]:
        """The person the backend follows in ``image`` (a frame or a region of one): every field, all missing when nobody is seen."""

    def detect(self, image: np.ndarray) -> dict[str, np.ndarray] | None:
        """The person found first in the still ``image`` (``"body"`` at least, and ``"outline"`` ``(K, 3)``:
        points whose box bounds that person, present where confidence > 0), or ``None``."""

    def reset(self) -> None:
        """Forget the tracking state (a new video, or ``track`` moving to another region)."""

    def close(self) -> None:
        """Release the models (idempotent); any later call raises."""

    def get_config(self) -> dict:
        """Constructor arguments: ``type(backend)(**backend.get_config())`` builds the same backend."""


#: backend name -> class following :class:`PoseBackend` (imported when first built)
BACKENDS = Registry("pose backend", PoseBackend)
BACKENDS.register("mediapipe", "stadnet_keras.pose.mediapipe_holistic:MediaPipeHolisticBackend",
                  help="MediaPipe Holistic: body, hands and the pose model's hand points")


def get_backend(name: str = "mediapipe", person=DEFAULT_PERSON, **kwargs):
    """Build a pose backend by name, wrapped in the person lock: what every command and recogniser uses.

    Args:
        name: a name of :data:`BACKENDS` (case-insensitive).
        person: whom to follow when several people are in view
            (:mod:`stadnet_keras.pose.person`; ``None``: the backend on the whole frame,
            no choice).
        **kwargs: the person lock's options (``roi_scale``, ``max_people``,
            ``reacquire_after``; :class:`~stadnet_keras.pose.person_lock.PersonLock`),
            the rest go to the backend's constructor.

    Returns:
        A :class:`~stadnet_keras.pose.person_lock.PersonLock` around the backend
        (``process_frame``, ``extract_frames``, ``extract_video``; a context manager).

    Raises:
        ValueError: an unknown name or a bad option, before any model is loaded where
            the option is the lock's.

    Example:
    >>> extractor = get_backend("mediapipe", person=0, visibility_threshold=0.5)  # doctest: +SKIP
    """
    from stadnet_keras.pose.person_lock import LOCK_OPTIONS, PersonLock, check_lock_options

    backend_class = BACKENDS.get(str(name).lower())
    lock_options = check_lock_options(person=person, **{key: kwargs.pop(key) for key in LOCK_OPTIONS if key in kwargs})
    return PersonLock(backend_class(**kwargs), **lock_options)


__all__ = ["BACKENDS", "PoseBackend", "get_backend"]
