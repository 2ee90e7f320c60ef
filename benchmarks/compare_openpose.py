"""MediaPipe Holistic backend vs real OpenPose on the two DGS clips of ../shared/data.

For every frame and each of the 8 upper-body joints present in both (OpenPose
confidence > 0, backend keypoint present), the distance between the two detections is
divided by that frame's OpenPose shoulder width (|RShoulder - LShoulder|). Reported:
the median over all (frame, joint) pairs, per-joint medians, the 90th percentile, and
how many joints only one of the two reports.

Run (from the project root):

    .venv/bin/python benchmarks/compare_openpose.py            # both clips, all frames
    .venv/bin/python benchmarks/compare_openpose.py --max-frames 30 --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

from stadnet_keras.pose.keypoints import L_SHOULDER, R_SHOULDER, UPPER_BODY, UPPER_BODY_NAMES, PoseSequence  # noqa: E402
from stadnet_keras.pose.openpose import read_openpose_dir  # noqa: E402

DEFAULT_DATA = PROJECT_ROOT.parent / "shared" / "data" / "openpose_dgs"
CLIPS = ("gebaerden", "linguistik")


def upper_body_agreement(estimate: PoseSequence, reference: PoseSequence) -> dict:
    """Distances of the 8 upper-body joints of ``estimate`` to ``reference``, in shoulder widths.

    Args:
        estimate: the backend's sequence (pixels of the same frames).
        reference: OpenPose's sequence for the same frames.

    Returns:
        dict with ``median`` (all present pairs), ``p90``, ``per_joint`` (name -> median),
        ``pairs`` (count compared), ``only_estimate`` / ``only_reference`` (joints one of
        the two reports and the other does not) and ``frames``.
    """
    frames = min(len(estimate), len(reference))
    ours = estimate.body[:frames][:, UPPER_BODY]
    theirs = reference.body[:frames][:, UPPER_BODY]
    shoulders = reference.body[:frames]
    shoulder_width = np.linalg.norm(shoulders[:, R_SHOULDER, :2] - shoulders[:, L_SHOULDER, :2], axis=-1)
    valid_width = (shoulders[:, R_SHOULDER, 2] > 0) & (shoulders[:, L_SHOULDER, 2] > 0) & (shoulder_width > 0)
    ours_present = ours[..., 2] > 0
    theirs_present = theirs[..., 2] > 0
    both = ours_present & theirs_present & valid_width[:, None]
    distance = np.linalg.norm(ours[..., :2] - theirs[..., :2], axis=-1) / np.where(valid_width, shoulder_width, 1.0)[:, None]
    per_joint = {
        name: (float(np.median(distance[both[:, column], column])) if both[:, column].any() else float("nan"))
        for column, name in enumerate(UPPER_BODY_NAMES)
    }
    return {
        "frames": int(frames),
        "pairs": int(both.sum()),
        "median": float(np.median(distance[both])) if both.any() else float("nan"),
        "p90": float(np.percentile(distance[both], 90)) if both.any() else float("nan"),
        "per_joint": per_joint,
        "per_joint_pairs": {name: int(both[:, column].sum()) for column, name in enumerate(UPPER_BODY_NAMES)},
        "only_estimate": int((ours_present & ~theirs_present).sum()),
        "only_reference": int((~ours_present & theirs_present).sum()),
        "shoulder_width_px": float(np.median(shoulder_width[valid_width])) if valid_width.any() else float("nan"),
    }


def run(data_dir=DEFAULT_DATA, clips=CLIPS, max_frames: int | None = None, **backend_kwargs) -> dict:
    """Extract each clip with the MediaPipe backend and compare with its OpenPose folder.

    Args:
        data_dir: folder with ``<clip>.mp4`` and ``<clip>/`` OpenPose JSON.
        clips: clip names.
        max_frames: only the first frames of each clip (None = all).
        **backend_kwargs: passed to ``get_backend("mediapipe", ...)``.

    Returns:
        ``{clip: upper_body_agreement(...) + {"ms_per_frame": ...}}`` plus ``"all"``
        (median over the pooled pairs of every clip) and ``"backend"`` (its config).
    """
    from stadnet_keras.pose.backends import get_backend

    data_dir = Path(data_dir)
    results: dict = {}
    pooled_estimates, pooled_references = [], []
    with get_backend("mediapipe", **backend_kwargs) as backend:
        results["backend"] = backend.get_config()
        for clip in clips:
            video = data_dir / f"{clip}.mp4"
            start = time.perf_counter()
            estimate = backend.extract_video(video, max_frames=max_frames)
            seconds = time.perf_counter() - start
            reference = read_openpose_dir(
                data_dir / clip, fps=estimate.fps, width=estimate.width, height=estimate.height, list_index=0
            )[: len(estimate)]
            entry = upper_body_agreement(estimate, reference)
            entry["ms_per_frame"] = 1000.0 * seconds / max(len(estimate), 1)
            results[clip] = entry
            pooled_estimates.append(estimate[: entry["frames"]])
            pooled_references.append(reference[: entry["frames"]])
    results["all"] = upper_body_agreement(
        PoseSequence.concatenate(pooled_estimates), PoseSequence.concatenate(pooled_references)
    )
    return results


def _format(results: dict) -> str:
    lines = [f"backend: {results['backend']}"]
    header = f"{'clip':<11} {'frames':>6} {'pairs':>5} {'median':>7} {'p90':>6} " + " ".join(
        f"{name:>9}" for name in UPPER_BODY_NAMES
    )
    lines.append(header)
    for clip, entry in results.items():
        if clip == "backend":
            continue
        lines.append(
            f"{clip:<11} {entry['frames']:>6} {entry['pairs']:>5} {entry['median']:>7.4f} {entry['p90']:>6.3f} "
            + " ".join(f"{entry['per_joint'][name]:>9.4f}" for name in UPPER_BODY_NAMES)
            + f"   only-MediaPipe {entry['only_estimate']}, only-OpenPose {entry['only_reference']}"
            + (f", {entry['ms_per_frame']:.1f} ms/frame" if "ms_per_frame" in entry else "")
        )
    lines.append("(distances in OpenPose shoulder widths, joints present in both)")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(DEFAULT_DATA), help="folder with the DGS clips and their OpenPose JSON")
    parser.add_argument("--clips", nargs="+", default=list(CLIPS))
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--visibility-threshold", type=float, default=0.3)
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    if not Path(args.data).is_dir():
        print(f"compare_openpose: data folder not found: {args.data}", file=sys.stderr)
        return 2
    results = run(args.data, args.clips, args.max_frames, visibility_threshold=args.visibility_threshold)
    print(_format(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
