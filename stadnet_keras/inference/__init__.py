"""End-to-end recognition from RGB video.

- :mod:`.offline`: :class:`Recognizer`, whole clips (pose -> :func:`stadnet_keras.clip.video_features`
  -> full StaDNet), and :func:`load_run`, what a training run directory provides.
- :mod:`.live`: :class:`StreamRecognizer`, a stream of frames with gesture spotting;
  :mod:`.pipelined` runs it with the pose stage in its own thread, and :mod:`.stream_outputs`
  writes what it gives (gesture lines, JSON lines, overlay video, preview window).
- :mod:`.results`: the records both report (top-k, static entries, frames, gestures).
"""

from stadnet_keras.inference.live import StreamRecognizer, scale_spotting
from stadnet_keras.inference.offline import Recognizer, RunArtifacts, full_model_from_run, load_run
from stadnet_keras.inference.results import FrameResult, GestureEvent, static_entry, top_k_entries

__all__ = [
    "FrameResult",
    "GestureEvent",
    "Recognizer",
    "RunArtifacts",
    "StreamRecognizer",
    "full_model_from_run",
    "load_run",
    "scale_spotting",
    "static_entry",
    "top_k_entries",
]
