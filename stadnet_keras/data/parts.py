"""The work folder of ``stadnet prepare`` (``OUT.parts``), its part files, and the disk they take.

``OUT.parts/`` holds ``config.json`` (the settings that change features,
:func:`~stadnet_keras.data.provenance.preparation_settings`) and one part per video in
flight, ``OUT.parts/<video id>.h5``: a one-sample features file in the schema of
:func:`part_schema`, written atomically by the process that computed the video
(:func:`stadnet_keras.data.store.write_part`). A rerun with other settings is refused
while the work folder, the store or ``OUT`` hold videos prepared otherwise
(:func:`check_earlier_work`; ``--restart`` discards them). :class:`DiskMeter` samples the
bytes the run's files hold (the summary's peak disk use).

Example:
>>> parts_directory("features.h5")
PosixPath('features.h5.parts')
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Sequence

from stadnet_keras.data.provenance import preparation_settings
from stadnet_keras.io import atomic_write_text


def parts_directory(out) -> Path:
    """``OUT.parts``: the work folder (``config.json`` and the parts in flight)."""
    out = Path(out)
    return out.with_name(out.name + ".parts")


def part_path(parts, record) -> Path:
    """``OUT.parts/<video id>.h5``: the part of a finished video (:func:`stadnet_keras.data.store.write_part`)."""
    return Path(parts) / f"{record.video_id}.h5"


def part_schema(config) -> dict:
    """The features schema of parts, store and output for ``config`` (a :class:`~stadnet_keras.config.PreparationConfig`)."""
    from stadnet_keras.data.hdf5 import features_schema

    if config.embed:  # prepare --embed: an embeddings file (prepare_embed)
        from stadnet_keras.data.prepare_embed import embedded_schema

        schema = embedded_schema(config)
    else:
        schema = features_schema(config.sequence_length, config.crop_size, static_labels=bool(config.static_labels),
                                 crop_encoding=config.crop_encoding, jpeg_quality=config.jpeg_quality)
    schema["video_fingerprint"] = ((2,), "i8")  # what each row was made from (prepare_video.video_fingerprint)
    return schema


def _changed(previous: dict, wanted: dict) -> list[str]:
    return sorted(key for key in set(previous) | set(wanted) if previous.get(key) != wanted.get(key))


def check_earlier_work(out, config, output: bool = True) -> None:
    """Refuse to mix: ``OUT.parts``, the store or (with ``output``) ``OUT`` prepared with other settings.

    Raises:
        ValueError: one line naming the file, the settings that differ and ``--restart``.
    """
    from stadnet_keras.data.hdf5 import partial_path
    from stadnet_keras.data.store import earlier_settings, previous_path

    wanted = preparation_settings(config)
    stored = parts_directory(out) / "config.json"
    candidates = [(parts_directory(out), json.loads(stored.read_text()) if stored.is_file() else None)]
    for path in (partial_path(out), previous_path(out)) + ((Path(out),) if output else ()):
        candidates.append((path, earlier_settings(path) if path.is_file() else None))
    for path, previous in candidates:
        if previous is not None and previous != wanted:
            changed = _changed(previous, wanted)
            raise ValueError(
                f"{path}: the finished videos there were prepared with other settings ({', '.join(changed)}); "
                f"rerun with --restart to discard them. Received: {json.dumps({k: wanted.get(k) for k in changed})}"
            )


def open_parts(out, config, restart: bool = False) -> Path:
    """Create (or check and reuse) the work folder of ``out``; ``restart`` also discards the store."""
    from stadnet_keras.data.hdf5 import partial_path
    from stadnet_keras.data.store import previous_path

    parts = parts_directory(out)
    if restart:
        if parts.exists():
            shutil.rmtree(parts)
        for path in (partial_path(out), previous_path(out)):
            if path.exists():
                path.unlink()
    check_earlier_work(out, config, output=not restart)
    parts.mkdir(parents=True, exist_ok=True)
    for stale in parts.glob(".*.tmp*"):  # a part being written when its run was killed
        stale.unlink()
    stored = parts / "config.json"
    if not stored.is_file():
        atomic_write_text(stored, json.dumps(preparation_settings(config), indent=2, sort_keys=True))
    return parts


class DiskMeter:
    """The bytes the run's files hold, sampled: the store, a store kept aside, the parts, ``OUT``.

    Args:
        out: the run's output.
        parts: its work folder.

    Attributes:
        peak: the most bytes sampled so far.
    """

    def __init__(self, out, parts: Path):
        from stadnet_keras.data.hdf5 import partial_path
        from stadnet_keras.data.store import previous_path

        self.files = [partial_path(out), previous_path(out), Path(out)]
        self.parts = parts
        self.peak = 0

    def sample(self, extra: Sequence[Path] = ()) -> int:
        """Bytes held now (``extra``: further files, e.g. a compacted copy being written)."""
        total = 0
        for path in [*self.files, *extra]:
            try:
                total += os.stat(path).st_size
            except OSError:
                pass
        try:
            with os.scandir(self.parts) as entries:
                total += sum(entry.stat().st_size for entry in entries if entry.is_file())
        except OSError:
            pass
        self.peak = max(self.peak, total)
        return total


__all__ = ["DiskMeter", "check_earlier_work", "open_parts", "part_path", "part_schema", "parts_directory"]
