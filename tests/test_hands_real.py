"""Real check: our hand crops against an automatic hand detector on real IsoGD clips.

The first three clips of ``../shared/data/isogd_sample/train/001`` (162 detected boxes),
MediaPipe Holistic pose (the default, person-locked backend), compared with
``hand_boxes/train/001/Label_M_x.txt`` by ``benchmarks/check_hand_boxes.py`` (each
detected box matched to the nearer of our two hands). Figures on these clips (MediaPipe
0.10.21, CPU) before the change to held hand keypoints (hand keypoints held in place by the filter, forearm
fallback) and after (held keypoints move with the wrist, the pose model's hand points
before the forearm), and the floors asserted:

===========================================  ======  =====  ==========  ===============
figure (clips 1-3)                           before  after  asserted    null (reversed)
===========================================  ======  =====  ==========  ===============
inside our crop, 1.5 m stand-in depth        0.864   0.926  >= 0.90     0.14
inside our crop, shipped depth               0.926   0.957  >= 0.94     0.25
centre within half a box side                0.870   0.914  >= 0.88     0.14
median centre distance / box diagonal        0.128   0.122  <= 0.16     0.98
median IoU with the box, shipped depth       0.306   0.308  >= 0.25     0.00
median crop side / box side, shipped depth   1.73    1.73   1.0 .. 2.5  -
===========================================  ======  =====  ==========  ===============

On all 40 sample clips (2109 boxes, ``benchmarks/check_hand_boxes.py``): inside 0.937 ->
0.986, median distance 0.131 -> 0.115 diagonals, within half a side 0.834 -> 0.947,
median IoU 0.339 -> 0.359, worst clip 0.76 -> 0.82, clips below 80 % inside 1 -> 0; the
null baseline stays at 0.65 inside. Per clip, 90 % of the 40 clips have at least 0.93
of their boxes inside and 0.83 within half a side, so pooled over three clips the floors
above sit below what the pipeline gives on any part of the sample, while the inside
and within-half floors fail if either fallback is undone (the "before" column). They
leave two to five boxes of room for MediaPipe's run-to-run and version differences
(its tracking changes a few frames) and for retrained depth weights, and stay far from
the null (our boxes of frame ``T-1-t`` compared with frame ``t``), so a broken centre,
side or rotation fails them. The centre distance and the within-half figure do not
depend on the depth; the 1.5 m stand-in checks localisation and rotation with a fixed
box size; the shipped estimators are checked when ``weights/depth`` holds them. The
crop is meant to be larger than the tight detector box (0.26 m around a ~0.19 m hand),
hence the ratio range: below 1 the crops would cut hands, above 2.5 they would be mostly
background, and a crop 1.6 times the box that holds it has an IoU of at most 0.39.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.mediapipe

CLIPS = (1, 2, 3)
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _check_module():
    spec = importlib.util.spec_from_file_location(
        "check_hand_boxes", PROJECT_ROOT / "benchmarks" / "check_hand_boxes.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def check(tmp_path_factory):
    pytest.importorskip("mediapipe", reason="the MediaPipe extra is not installed")
    return _check_module(), tmp_path_factory.mktemp("pose_cache")


def _run(check, shared_data, depth):
    module, cache = check
    shared_data("isogd_sample", "train", "001")
    shared_data("isogd_sample", "hand_boxes", "train", "001")
    return module.check_clips(list(CLIPS), cache_dir=cache, depth_estimators=depth, progress=False)


def test_hand_centres_and_crops_match_detector(check, shared_data):
    result = _run(check, shared_data, check[0].ConstantDepth(1.5))
    summary = result["summary"]
    assert summary["detected_boxes"] == 162
    assert summary["matched"] == 1.0
    assert summary["median_distance_diagonal"] <= 0.16, summary
    assert summary["inside"] >= 0.90, summary
    assert summary["within_half_side"] >= 0.88, summary
    # The figures are far from what the wrong moment of the same clip gives.
    assert summary["time_reversed_inside"] < summary["inside"] - 0.4, summary
    assert summary["time_reversed_within_half_side"] < summary["within_half_side"] - 0.4, summary
    # Where the hand model saw nothing (37 boxes here), the pose model's hand points take
    # over: median distance 0.23 diagonals on these clips, 0.15 on all 40 (null ~1).
    assert summary["pose_hand_boxes"] >= 20 and summary["pose_hand_median_distance_diagonal"] <= 0.30, summary
    for record in result["records"]:
        # Records are internally consistent: inside a box of side s means within s / sqrt(2),
        # and within half a detected box side means closer than that.
        if record["inside"]:
            assert record["distance"] <= record["crop_side"] / np.sqrt(2) + 1e-6
        if record["within_half_side"]:
            assert record["distance"] <= record["side"] / 2 + 1e-6
        assert 0.0 <= record["iou"] <= 1.0


def test_shipped_depth_estimators_give_crops_that_cover_the_hands(check, shared_data):
    from stadnet_keras.depth.estimators import CONFIG_FILE, default_weights_directory, load_depth_estimators

    weights = default_weights_directory()
    if not (weights / CONFIG_FILE).is_file():
        pytest.skip(f"no shipped depth estimators in {weights} (train them with `stadnet train-depth`)")

    summary = _run(check, shared_data, load_depth_estimators())["summary"]
    assert summary["inside"] >= 0.94, summary
    assert summary["median_distance_diagonal"] <= 0.16, summary
    assert summary["median_iou"] >= 0.25 and summary["time_reversed_median_iou"] < 0.1, summary
    assert 1.0 <= summary["median_crop_over_box_side"] <= 2.5, summary
    assert summary["time_reversed_inside"] < summary["inside"] - 0.4, summary
