"""``failures.csv``: the one list of the videos a batch command could not process, and why.

Every batch command that goes on past a bad video (``stadnet prepare``, ``stadnet
merge``, ``stadnet extract-pose``, ``extract-pose --from``) or photo (``stadnet
train-static`` on photos of people) lists what failed in a CSV of these columns, one
row per video or photo, in the order of the command's input::

    video,label,split,reason,message

``video`` is the video as the command names it (a record's relative path for
``prepare``, the file for ``extract-pose``); ``label`` and ``split`` are the record's
(empty where the command has none); ``reason`` is one code of :data:`FAILURE_REASONS`;
``message`` is one line for a person (file, frame, what was expected). The file is
written atomically (:mod:`stadnet_keras.io`) and rewritten by every run: it lists the
failures of the latest one. ``prepare`` writes ``<out without .h5>.failures.csv``
(:func:`default_failures_path`), ``extract-pose`` and ``train-static`` ``DIR/failures.csv``
(:data:`FAILURES_FILE`).

Standard library only (a leaf: the pose stage writes it too).

Example:
>>> rows = read_failures("features.failures.csv")         # doctest: +SKIP
>>> [(row["video"], row["reason"]) for row in rows]       # doctest: +SKIP
[('train/001/M_00002.avi', 'video_unreadable')]
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Sequence

from stadnet_keras.io import atomic_write_text

#: the columns of ``failures.csv``, in order
FAILURE_COLUMNS = ("video", "label", "split", "reason", "message")
#: the failure codes of every writer, with what each means
FAILURE_REASONS = {
    "video_missing": "the video file is not there",
    "video_unreadable": "the video cannot be decoded (no container, no decodable frame)",
    "too_short": "fewer decodable frames than the minimum (prepare --min-frames)",
    "pose_missing": "no pose file or OpenPose folder for the video",
    "pose_invalid": "the pose file cannot be read",
    "pose_too_short": "the pose has fewer frames than the video",
    "unknown_label": "a label outside the known classes",
    "static_labels": "the per-frame static label file is missing or wrong",
    "no_person": "no person in any frame (an all-zero sample)",
    "no_hand": "no hand found in a photo (train-static on photos of people)",
    "duplicate_output": "another input of the run writes the same output folder",
    "error": "anything else: an exception (its type first) or a worker process that died",
}
#: the failures file of a command that writes a folder (``extract-pose``): ``DIR/failures.csv``
FAILURES_FILE = "failures.csv"


class VideoFailure(Exception):
    """A video that cannot be processed, with a reason code from :data:`FAILURE_REASONS`.

    Args:
        reason: the code.
        message: one line for a person.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = check_reason(reason)
        self.message = message


def check_reason(reason: str) -> str:
    """``reason`` when it is a code of :data:`FAILURE_REASONS`.

    Raises:
        ValueError: an unknown code.
    """
    if reason not in FAILURE_REASONS:
        raise ValueError(f"a failure reason must be one of {', '.join(FAILURE_REASONS)}. Received: {reason!r}")
    return reason


def failure_of(error: BaseException) -> dict:
    """``{"reason", "message"}`` of an exception: a :class:`VideoFailure`'s own, else ``error`` with the type first.

    Example:
    >>> failure_of(VideoFailure("too_short", "a.avi: 3 frames")), failure_of(KeyError("pose"))
    ({'reason': 'too_short', 'message': 'a.avi: 3 frames'}, {'reason': 'error', 'message': "KeyError: 'pose'"})
    """
    if isinstance(error, VideoFailure):
        return {"reason": error.reason, "message": error.message}
    return {"reason": "error", "message": f"{type(error).__name__}: {error}"}


def default_failures_path(out) -> Path:
    """``features.h5`` -> ``features.failures.csv``: the failures beside an output file."""
    out = Path(out)
    return out.with_name((out.stem if out.suffix in (".h5", ".hdf5") else out.name) + ".failures.csv")


def write_failures(path, failures: Sequence[dict]) -> Path:
    """Write ``failures.csv`` (header only when there are none), atomically.

    Args:
        path: the CSV.
        failures: one dict per video with ``video``, ``reason``, ``message`` and
            optionally ``label``, ``split``.

    Raises:
        ValueError: a reason outside :data:`FAILURE_REASONS`.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(FAILURE_COLUMNS)
    for failure in failures:
        writer.writerow([failure["video"], failure.get("label", ""), failure.get("split", ""),
                         check_reason(failure["reason"]), failure["message"].replace("\n", " ")])
    atomic_write_text(Path(path), buffer.getvalue())
    return Path(path)


def read_failures(path) -> list[dict]:
    """Rows of a ``failures.csv`` as dicts (the keys of :data:`FAILURE_COLUMNS`)."""
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


__all__ = ["FAILURES_FILE", "FAILURE_COLUMNS", "FAILURE_REASONS", "VideoFailure", "check_reason",
           "default_failures_path", "failure_of", "read_failures", "write_failures"]
