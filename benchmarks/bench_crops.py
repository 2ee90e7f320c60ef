"""Benchmark of the oriented hand crops (``stadnet_keras.hands``), CPU.

Measures, as median milliseconds over repeats:

- ``frame_ms``: both hands of one frame (geometry, the affine matrices, two
  ``cv2.warpAffine`` to ``S x S``), for 320 x 240 (IsoGD) and 1920 x 1080 frames;
- ``video_ms``: both hands of a 40-frame video held in memory (``crop_hands`` twice);
- ``video_features_ms``: :func:`~stadnet_keras.clip.video_features` on the 40 frames
  (skeleton filter, descriptors, geometry, crops) with a constant-depth stand-in, i.e.
  everything but the depth networks.

Run:
    .venv/bin/python benchmarks/bench_crops.py [--size 224] [--repeats 15]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
if str(PROJECT_ROOT) not in sys.path:
    sys.path.insert(0, str(PROJECT_ROOT))

from stadnet_keras.clip import video_features  # noqa: E402
from stadnet_keras.hands import box_sides, crop_hands, forearm_angles, hand_centres  # noqa: E402
from stadnet_keras.pose.keypoints import L_ELBOW, L_SHOULDER, L_WRIST, NECK, NOSE, R_ELBOW, R_SHOULDER, R_WRIST, PoseSequence  # noqa: E402

FRAMES = 40


class _ConstantDepth:
    def predict(self, body_ref):
        return {key: np.full(len(body_ref), 1.5, np.float32) for key in ("neck", "left", "right")}


def _scene(frames: int, height: int, width: int, seed: int = 0):
    """Random frames and a moving upper body with both hands seen, in the frames' pixels."""
    rng = np.random.default_rng(seed)
    images = rng.integers(0, 256, (frames, height, width, 3), dtype=np.uint8)
    scale = height / 240.0
    joints = {NECK: (160, 100), NOSE: (160, 70), R_SHOULDER: (130, 102), L_SHOULDER: (190, 102),
              R_ELBOW: (120, 150), R_WRIST: (110, 120), L_ELBOW: (200, 150), L_WRIST: (220, 130)}
    body = np.zeros((frames, 25, 3), np.float32)
    for index, (x, y) in joints.items():
        body[:, index] = (x * scale, y * scale, 1.0)
    body[:, :8, :2] += rng.normal(0, 2 * scale, (frames, 8, 2))
    hands = {}
    for name, wrist in (("hand_left", L_WRIST), ("hand_right", R_WRIST)):
        hand = np.zeros((frames, 21, 3), np.float32)
        hand[..., :2] = body[:, wrist, None, :2] + rng.normal(0, 6 * scale, (frames, 21, 2))
        hand[..., 2] = 1.0
        hands[name] = hand
    sequence = PoseSequence(body, hands["hand_left"], hands["hand_right"], fps=10.0, width=width, height=height)
    return images, sequence


def _median_ms(function, repeats: int) -> float:
    function()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def _crop_both(images, sequence, size):
    reference = sequence.to_reference_frame()
    for side, hand in (("left", reference.hand_left), ("right", reference.hand_right)):
        centres, present = hand_centres(reference.body, hand, side)
        sides = box_sides(np.full(len(sequence), 1.5))
        crop_hands(images, centres, sides, forearm_angles(reference.body, side), present, sequence.height, size)


def run(size: int = 224, repeats: int = 15) -> dict:
    """Benchmark figures (median ms) as a dict."""
    import cv2

    results = {"size": size, "frames_per_video": FRAMES, "repeats": repeats,
               "opencv_threads": cv2.getNumThreads()}
    for label, (height, width) in {"240p": (240, 320), "1080p": (1080, 1920)}.items():
        images, sequence = _scene(FRAMES, height, width)
        results[f"frame_ms_{label}"] = round(_median_ms(lambda: _crop_both(images[:1], sequence[:1], size), repeats * 4), 3)
        results[f"video_ms_{label}"] = round(_median_ms(lambda: _crop_both(images, sequence, size), repeats), 2)
        results[f"video_features_ms_{label}"] = round(
            _median_ms(lambda: video_features(images, sequence, _ConstantDepth(), size=size), repeats), 2
        )
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="hand-crop benchmark")
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args(argv)
    print(json.dumps(run(args.size, args.repeats), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
