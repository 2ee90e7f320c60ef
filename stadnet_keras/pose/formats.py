"""Pose input from the tools the field uses: one registered reader per format, chosen by name or detected.

==================  ==========================================  ===================================
``--pose-format``   what ``--pose-dir`` (or the input) names    reader (mapping table there)
==================  ==========================================  ===================================
``openpose``        a folder of ``<name>_<12-digit frame>       :func:`.openpose.read_openpose_dir`
                    _keypoints.json`` (OpenPose 1.0-1.3)
``mmpose``          COCO-WholeBody 133 (or COCO-17) JSON as     :func:`.wholebody.read_mmpose`
                    MMPose writes it: one file per video, or a
                    folder of per-image files
``mediapipe-json``  MediaPipe Holistic landmark lists saved as  :func:`.landmarks_json.read_mediapipe_json`
                    JSON (one file per video)
``pose-format``     a ``.pose`` file of the ``pose-format``     :func:`.poseformat.read_pose_file`
                    package (holistic, OpenPose or WholeBody)
``auto``            any of the above, recognised by its         :func:`detect_pose_format`
                    layout (the default)
==================  ==========================================  ===================================

Each format is a class following :class:`PoseFormat`, registered in :data:`POSE_FORMATS`
under its ``--pose-format`` name; adding a format is writing one such class, and
detection, the recursive search of :func:`find_pose_inputs`, ``--pose-format`` and
``extract-pose --from`` know it. Detection tries the formats in registration order:
a folder is the first format's that claims it as one video's input (else its first
``*.json`` file decides); a file whose suffix belongs to a non-JSON format is that
format's; a JSON file is the first format's that claims its content.

Every reader returns the same :class:`~stadnet_keras.pose.keypoints.PoseSequence` (BODY_25
body and OpenPose hands, pixels) and follows the same ``person`` value
(:mod:`stadnet_keras.pose.person`) where a frame holds several people, so the rest of the
pipeline never knows which tool made the pose. :func:`convert_to_openpose` writes any
of them as OpenPose JSON per frame (``stadnet extract-pose --from FORMAT``).

No Keras import in this module.

Example:
>>> sequence = read_pose("mmpose_out/clip.json", format="mmpose", fps=25, width=640, height=480)  # doctest: +SKIP
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Protocol

from stadnet_keras.pose.keypoints import PoseSequence
from stadnet_keras.pose.person import DEFAULT_PERSON, check_person
from stadnet_keras.registry import Registry


class PoseFormat(Protocol):
    """What a pose file format provides (registered in :data:`POSE_FORMATS`; built without arguments)."""

    #: the file suffix of one video's input (``".json"``, ``".pose"``); ``None``: a folder of frame files
    suffix: str | None

    def is_video_folder(self, folder: Path) -> bool:
        """Whether ``folder`` is one video's input in this format (OpenPose frames, per-image files)."""

    def video_folders(self, root: Path) -> list[Path]:
        """The folders under ``root`` (recursively) that are one video's input each; ``[]`` for file formats."""

    def claims(self, document) -> bool:
        """Whether a parsed JSON document is in this format (``False`` for non-JSON formats); may raise a
        one-line ``ValueError`` for a near miss (one OpenPose frame instead of its folder)."""

    def read(self, path: Path, fps: float | None, width: int, height: int, person, **options) -> PoseSequence:
        """One video's pose: ``fps`` ``None`` = the file's (else 30), ``width`` / ``height`` 0 = the file's or unknown."""


#: format name -> class following :class:`PoseFormat` (``help``: what it reads, for ``--help`` and errors)
POSE_FORMATS = Registry("pose format", PoseFormat)


def _first_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable JSON file, so its pose format is unknown. Received: {error}") from None


def _first_entry(document):
    """The first non-empty entry of a JSON list, or ``None``."""
    return next((entry for entry in document if entry), None)


class _FileFormat:
    """Defaults of the formats that store one video per file."""

    suffix = ".json"

    def is_video_folder(self, folder: Path) -> bool:
        return False

    def video_folders(self, root: Path) -> list[Path]:
        return []

    def claims(self, document) -> bool:
        return False


@POSE_FORMATS.register("openpose", help="a folder of OpenPose *_keypoints.json frames")
class OpenPoseFormat(_FileFormat):
    suffix = None

    def is_video_folder(self, folder: Path) -> bool:
        from stadnet_keras.pose.openpose import list_openpose_frames

        return bool(list_openpose_frames(folder))

    def video_folders(self, root: Path) -> list[Path]:
        folders = sorted({path.parent for path in root.rglob("*_keypoints.json")})
        return [folder for folder in folders if self.is_video_folder(folder)]

    def claims(self, document) -> bool:
        if isinstance(document, dict) and "people" in document:
            raise ValueError("one OpenPose frame; give the folder that holds all frames of the video. "
                             "Received: a single frame file")
        return False

    def read(self, path, fps, width, height, person, **options) -> PoseSequence:
        from stadnet_keras.pose.openpose import read_openpose_dir

        return read_openpose_dir(path, fps=fps or 30.0, width=width, height=height, person=person, **options)


@POSE_FORMATS.register("mmpose", help="COCO-WholeBody JSON as MMPose writes it (per video, or a folder of per-image files)")
class MMPoseFormat(_FileFormat):
    def is_video_folder(self, folder: Path) -> bool:
        """A folder of per-image prediction files (each a list of instances, not a video's frames)."""
        files = sorted(folder.glob("*.json"))
        if not files:
            return False
        try:
            document = _first_json(files[0])
        except ValueError:
            return False
        if isinstance(document, dict):
            document = document.get("instance_info")
        return isinstance(document, list) and not any(isinstance(entry, dict) and "instances" in entry for entry in document)

    def claims(self, document) -> bool:
        if isinstance(document, dict):
            return "instance_info" in document
        if isinstance(document, list):
            first = _first_entry(document)
            return first is None or (isinstance(first, dict) and ("instances" in first or "keypoints" in first))
        return False

    def read(self, path, fps, width, height, person, **options) -> PoseSequence:
        from stadnet_keras.pose.wholebody import read_mmpose

        return read_mmpose(path, fps=fps or 30.0, width=width, height=height, person=person, **options)


@POSE_FORMATS.register("mediapipe-json", help="MediaPipe Holistic landmark lists saved as JSON (one file per video)")
class MediaPipeJsonFormat(_FileFormat):
    def claims(self, document) -> bool:
        from stadnet_keras.pose.landmarks_json import FORMAT_NAME, LANDMARK_KEYS

        if isinstance(document, dict):
            return document.get("format") == FORMAT_NAME or isinstance(document.get("frames"), list)
        if isinstance(document, list):
            first = _first_entry(document)
            return isinstance(first, dict) and any(key in first for key in LANDMARK_KEYS)
        return False

    def read(self, path, fps, width, height, person, **options) -> PoseSequence:
        """One person per frame in these files, so ``person`` has nothing to choose."""
        from stadnet_keras.pose.landmarks_json import read_mediapipe_json

        return read_mediapipe_json(path, fps=fps, width=width, height=height, **options)


@POSE_FORMATS.register("pose-format", help="a .pose file of the pose-format package")
class PoseFileFormat(_FileFormat):
    suffix = ".pose"

    def read(self, path, fps, width, height, person, **options) -> PoseSequence:
        from stadnet_keras.pose.poseformat import read_pose_file

        return read_pose_file(path, fps=fps, width=width, height=height, person=person, **options)


#: every value ``format`` accepts
FORMAT_CHOICES = ("auto", *POSE_FORMATS)


def _formats() -> list[tuple[str, PoseFormat]]:
    return [(name, POSE_FORMATS.get(name)()) for name in POSE_FORMATS]


def _check_format(format: str) -> None:
    if format not in FORMAT_CHOICES:
        raise ValueError(f"unknown pose format; expected one of {', '.join(FORMAT_CHOICES)}. Received: {format!r}")


def _json_format(document, path: Path) -> str:
    for name, reader in _formats():
        try:
            if reader.claims(document):
                return name
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None
    raise ValueError(
        f"{path}: not a pose layout this package reads ({', '.join(POSE_FORMATS)}). "
        f"Received: a JSON {type(document).__name__}"
    )


def detect_pose_format(path) -> str:
    """The format of a pose input (a file or a folder), recognised by its layout (module docstring).

    Args:
        path: a ``.pose`` file, a JSON file, or a folder (OpenPose frames or per-image
            MMPose files).

    Returns:
        A name of :data:`POSE_FORMATS`.

    Example:
    >>> detect_pose_format("openpose/clip")  # doctest: +SKIP
    'openpose'
    """
    path = Path(path)
    if path.is_dir():
        for name, reader in _formats():
            if reader.is_video_folder(path):
                return name
        files = sorted(path.glob("*.json"))
        if files:
            return _json_format(_first_json(files[0]), files[0])
        raise ValueError(f"{path}: no pose files (OpenPose *_keypoints.json, MMPose *.json) in this folder. Received: {len(list(path.iterdir()))} other entries")
    if not path.exists():
        raise ValueError(f"{path}: pose input not found. Received: a path that does not exist")
    for name, reader in _formats():
        if reader.suffix not in (None, ".json") and path.suffix.lower() == reader.suffix:
            return name
    return _json_format(_first_json(path), path)


#: suffixes tried, in this order, for a pose input named without one (``<pose root>/<video stem>``)
INPUT_SUFFIXES = (".json", ".pose")


def pose_input(path) -> Path | None:
    """The pose input for ``path``: ``path`` itself when it exists (a folder or a file), else
    ``<path>.json`` or ``<path>.pose`` beside it, else ``None``.

    This is how ``<pose root>/<video path without suffix>`` names either an OpenPose
    folder or one video's MMPose / MediaPipe JSON file or ``.pose`` file.

    Example:
    >>> pose_input("pose_root/train/001/M_00001")  # doctest: +SKIP
    PosixPath('pose_root/train/001/M_00001.pose')
    """
    path = Path(path)
    if path.exists():
        return path
    for suffix in INPUT_SUFFIXES:
        candidate = path.parent / (path.name + suffix)
        if candidate.is_file():
            return candidate
    return None


def read_pose(path, format: str = "auto", fps: float | None = None, width: int = 0, height: int = 0,
              person=DEFAULT_PERSON, **options) -> PoseSequence:
    """Read one video's pose, in any format of :data:`POSE_FORMATS`, into a :class:`PoseSequence`.

    Args:
        path: the pose input (file or folder, as the format stores one video); a path
            that does not exist is looked up with :func:`pose_input` (``.json``, ``.pose``).
        format: a name of :data:`FORMAT_CHOICES`; ``"auto"`` detects it.
        fps: the video's frame rate; ``None`` takes the file's where it has one (else 30).
        width: the video's frame width in pixels (0: the file's, or unknown).
        height: the video's frame height (0: the file's, or unknown).
        person: whom to follow when a frame holds several people
            (:mod:`stadnet_keras.pose.person`; one person per frame in MediaPipe JSON, so
            unused there).
        **options: passed to the reader: ``visibility_threshold``, ``score_threshold``.

    Returns:
        The sequence; its ``width`` and ``height`` are the video's when given.

    Raises:
        ValueError: unknown format or person, unreadable input, or a pixel format whose
            frame size contradicts the video's.
    """
    path = pose_input(path) or Path(path)
    _check_format(format)
    person = check_person(person)
    if format == "auto":
        format = detect_pose_format(path)
    return POSE_FORMATS.get(format)().read(path, fps=fps, width=width, height=height, person=person, **options)


# --------------------------------------------------------------------------- conversion
def _detected_or_auto(path: Path) -> str:
    try:
        return detect_pose_format(path)
    except ValueError:  # reported for this input when it is read, not for the whole listing
        return "auto"


def find_pose_inputs(input_path, format: str = "auto") -> list[tuple[Path, Path, str]]:
    """The videos' pose inputs under ``input_path``: ``(input, output sub-folder, format)`` each.

    A file, or a folder that is one video's input (OpenPose frames, per-image MMPose
    files), is one video named after it. Any other folder is searched recursively: for
    OpenPose, every folder holding frames; for the file formats, every file with their
    suffix (``.json``; ``.pose``). Sub-folders are kept in the output names.

    Args:
        input_path: a pose file or folder.
        format: a name of :data:`FORMAT_CHOICES`.

    Returns:
        Sorted list of ``(path, relative output folder, format)``; the format is
        ``"auto"`` for a file whose layout is not recognised (reading it then fails).
    """
    input_path = Path(input_path)
    _check_format(format)
    if not input_path.exists():
        raise ValueError(f"{input_path}: pose input not found. Received: a path that does not exist")
    if input_path.is_file():
        return [(input_path, Path(input_path.stem), format if format != "auto" else detect_pose_format(input_path))]
    wanted = [(name, reader) for name, reader in _formats() if format in ("auto", name)]
    for name, reader in wanted:
        if reader.is_video_folder(input_path):
            return [(input_path, Path(input_path.name), name)]
    found = []
    for name, reader in wanted:
        found += [(folder, folder.relative_to(input_path), name) for folder in reader.video_folders(input_path)]
    chosen_suffix = POSE_FORMATS.get(format)().suffix if format != "auto" else None
    suffixes = {chosen_suffix} if chosen_suffix else {reader.suffix for _, reader in _formats() if reader.suffix}
    folders = {item[0] for item in found}
    for path in sorted(input_path.rglob("*")):
        if path.is_file() and path.suffix.lower() in suffixes and path.parent not in folders and not path.name.startswith("."):
            if path.name == "extract_pose.done.json":
                continue
            relative = path.relative_to(input_path)
            found.append((path, relative.parent / path.stem, format if format != "auto" else _detected_or_auto(path)))
    if not found:
        raise ValueError(f"{input_path}: no pose inputs ({format}) in this folder or below. Received: none")
    return sorted(found)


def convert_to_openpose(input_path, out, format: str = "auto", fps: float | None = None, width: int = 0,
                        height: int = 0, force: bool = False, **options):
    """Write OpenPose JSON per frame from pose files of any :data:`POSE_FORMATS` (``stadnet extract-pose --from``).

    Each input of :func:`find_pose_inputs` becomes ``out/<sub-folder>/<name>/<name>_<12-digit
    frame>_keypoints.json`` (what :func:`stadnet_keras.pose.extract.extract_one` writes for a
    video), then its done-marker, so reruns skip it; failures go to ``out/failures.csv``.

    Args:
        input_path: a pose file or folder (see :func:`find_pose_inputs`).
        out: output folder.
        format: a name of :data:`FORMAT_CHOICES`.
        fps: frame rate recorded in the marker (default: the file's, else 30).
        width: frame size for the formats that need it (MediaPipe's normalised landmarks).
        height: frame height.
        force: redo inputs that are already converted.
        **options: passed to :func:`read_pose`.

    Returns:
        A :class:`~stadnet_keras.pose.extract.ExtractResult` (counts, failures and where they are listed).
    """
    from stadnet_keras import __version__
    from stadnet_keras.io import atomic_write_text
    from stadnet_keras.failures import FAILURES_FILE, write_failures
    from stadnet_keras.pose.extract import DONE_MARKER, ExtractResult, is_done
    from stadnet_keras.pose.openpose import list_openpose_frames, write_openpose_dir

    out = Path(out)
    done = skipped = 0
    failures: list[dict] = []
    for source, relative, source_format in find_pose_inputs(input_path, format):
        folder = out / relative
        if is_done(folder) and not force:
            skipped += 1
            continue
        try:
            started = time.perf_counter()
            sequence = read_pose(source, format=source_format, fps=fps, width=width, height=height, **options)
            folder.mkdir(parents=True, exist_ok=True)
            (folder / DONE_MARKER).unlink(missing_ok=True)
            for _, stale in list_openpose_frames(folder):
                stale.unlink()
            write_openpose_dir(sequence, folder, folder.name)
            marker = {"video": None, "source": str(source), "source_format": source_format, "frames": len(sequence),
                      "fps": sequence.fps, "width": sequence.width, "height": sequence.height,
                      "backend": f"converted from {source_format}", "seconds": round(time.perf_counter() - started, 3),
                      "version": __version__}
            atomic_write_text(folder / DONE_MARKER, json.dumps(marker, indent=1))
            done += 1
        except ValueError as error:
            failures.append({"video": str(source), "reason": "pose_invalid", "message": " ".join(str(error).split())})
    out.mkdir(parents=True, exist_ok=True)
    return ExtractResult(done, skipped, failures, write_failures(out / FAILURES_FILE, failures))


__all__ = [
    "FORMAT_CHOICES",
    "POSE_FORMATS",
    "PoseFormat",
    "convert_to_openpose",
    "detect_pose_format",
    "find_pose_inputs",
    "pose_input",
    "read_pose",
]
