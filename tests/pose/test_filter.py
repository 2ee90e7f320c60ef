"""Tests of the skeleton filter (§5.1.1, Eqs. 1-2; docs/architecture.md#skeleton-filter).

The hand-worked tests use one keypoint whose raw frames are numbered; a window is written
down as the raw frame each slot holds (``None`` = missing), worked out by hand from the
rules, and the expected output is the renormalised Gaussian mean of that window, computed
here with an explicit formula.
"""

import math

import numpy as np
import pytest

from stadnet_keras.pose.filter import (
    PoseStreamFilter,
    SkeletonFilter,
    filter_keypoints,
    filter_pose,
    gaussian_weights,
)
from stadnet_keras.pose.keypoints import PoseSequence, present_mask

W1 = math.exp(-0.5)  # Gaussian tap at distance 1 frame, sigma = 1
W2 = math.exp(-2.0)  # distance 2


# --------------------------------------------------------------------------- helpers
def one_joint(rows):
    """Raw frames of one keypoint from ``(x, y, confidence)`` rows or ``None`` (missing)."""
    points = np.zeros((len(rows), 1, 3), np.float32)
    for index, row in enumerate(rows):
        if row is not None:
            points[index, 0] = row
    return points


def expected_mean(points, sources, weights):
    """Renormalised Gaussian mean of a window given as raw frame indices (``None`` = missing)."""
    centre = (len(sources) - 1) // 2
    if sources[centre] is None:
        return np.zeros(3)
    numerator, denominator = np.zeros(3), 0.0
    for weight, source in zip(weights, sources):
        if source is not None:
            numerator += weight * points[source, 0].astype(np.float64)
            denominator += weight
    return numerator / denominator


def run_stream(points, **kwargs):
    """Push every frame; return (per-push outputs, per-push window states, flush outputs)."""
    stream = SkeletonFilter(points.shape[1], **kwargs)
    outputs, states = [], []
    for frame in points:
        outputs.append(stream.push(frame))
        states.append(stream.state())
    return outputs, states, stream.flush()


def check_trace(points, trace, flushed, **kwargs):
    """``trace``: per push ``(window sources, counter, expected output sources or 'none')``."""
    window = kwargs.get("window", 7)
    weights = [math.exp(-((k - (window - 1) / 2) ** 2) / 2.0) for k in range(window)]
    outputs, states, flush = run_stream(points, **kwargs)
    for step, ((sources, counter, output_sources), output, state) in enumerate(zip(trace, outputs, states)):
        expected_values = np.array(
            [points[s, 0] if s is not None else np.zeros(3, np.float32) for s in sources], np.float32
        )
        np.testing.assert_array_equal(state["present"][:, 0], [s is not None for s in sources], err_msg=f"push {step}")
        np.testing.assert_array_equal(state["values"][:, 0], expected_values, err_msg=f"push {step}")
        assert state["counter"][0] == counter, f"push {step}: counter {state['counter'][0]} != {counter}"
        if output_sources == "none":
            assert output is None, f"push {step} should not output yet"
        else:
            np.testing.assert_allclose(
                output[0], expected_mean(points, output_sources, weights), rtol=1e-6, err_msg=f"push {step}"
            )
    assert len(flush) == len(flushed)
    for index, (output, output_sources) in enumerate(zip(flush, flushed)):
        np.testing.assert_allclose(
            output[0], expected_mean(points, output_sources, weights), rtol=1e-6, err_msg=f"flush {index}"
        )
    offline = filter_keypoints(points, **kwargs)
    streamed = np.stack([o for o in outputs if o is not None] + flush)
    np.testing.assert_array_equal(offline, streamed)
    return offline


def reference_filter(points, window=7, max_replacements=7, sigma=1.0, threshold=0.0):
    """Plain-Python, one-keypoint-at-a-time transcription of the rules (independent check)."""
    frames, joints, _ = points.shape
    half = (window - 1) // 2
    weights = [math.exp(-((k - half) ** 2) / (2 * sigma * sigma)) for k in range(window)]
    output = np.zeros((frames, joints, 3), np.float32)
    padded = [0] * half + list(range(frames)) + [frames - 1] * half
    for joint in range(joints):
        slots, counter = [None] * window, 0
        for step, frame_index in enumerate(padded):
            raw = points[frame_index, joint]
            sample = tuple(float(v) for v in raw) if raw[2] > threshold else None
            slots = slots[1:] + [sample]
            earlier = slots[:-1]
            if sample is None:
                if counter >= max_replacements and counter > 0:
                    slots, counter = [None] * window, 0
                elif all(s is not None for s in earlier) and counter < max_replacements:
                    slots[-1] = slots[-2]
                    counter += 1
                else:
                    counter = 0
            else:
                if all(s is None for s in earlier):
                    slots = [sample] * window
                counter = 0
            if step >= 2 * half and slots[half] is not None:
                numerator, denominator = [0.0, 0.0, 0.0], 0.0
                for weight, slot in zip(weights, slots):
                    if slot is not None:
                        for channel in range(3):
                            numerator[channel] += weight * slot[channel]
                        denominator += weight
                output[step - 2 * half, joint] = [value / denominator for value in numerator]
    return output


def random_sequence(rng, frames, joints, burst=12):
    """Random keypoints with isolated misses, long bursts and some never-seen joints."""
    points = np.zeros((frames, joints, 3), np.float32)
    points[..., :2] = rng.uniform(0, 1000, (frames, joints, 2))
    points[..., 2] = rng.uniform(0.05, 1.0, (frames, joints))
    missing = rng.random((frames, joints)) < rng.uniform(0.0, 0.5)
    for joint in range(joints):
        for _ in range(rng.integers(0, 3)):
            start = rng.integers(0, frames)
            missing[start : start + rng.integers(1, burst), joint] = True
    missing[:, rng.random(joints) < 0.1] = True
    points[missing] = 0.0
    return points


# --------------------------------------------------------------------------- hand-worked branches
def test_gaussian_weights_formula():
    np.testing.assert_allclose(gaussian_weights(5, 1.0), [W2, W1, 1.0, W1, W2])
    np.testing.assert_allclose(gaussian_weights(3, 2.0), [math.exp(-1 / 8), 1.0, math.exp(-1 / 8)])


def test_replacement_copies_previous_frame_and_counts():
    # K = 3, r̄ = 2. Frames 3 and 4 are missing; each is replaced by the frame before it
    # (a copy of raw frame 2, confidence included), counter 1 then 2; frame 5 resets it.
    points = one_joint([(1, 10, 0.9), (2, 20, 0.8), (3, 30, 0.5), None, None, (6, 60, 0.6)])
    trace = [
        ([0, 0, 0], 0, "none"),  # replica of frame 0 then frame 0: back-filled window
        ([0, 0, 1], 0, [0, 0, 1]),  # output frame 0
        ([0, 1, 2], 0, [0, 1, 2]),  # frame 1
        ([1, 2, 2], 1, [1, 2, 2]),  # frame 3 missing -> copy of K-1 (raw 2); output frame 2
        ([2, 2, 2], 2, [2, 2, 2]),  # frame 4 missing -> copy again; output frame 3 = raw 2
        ([2, 2, 5], 0, [2, 2, 5]),  # frame 5 present: counter reset; output frame 4
    ]
    offline = check_trace(points, trace, flushed=[[2, 5, 5]], window=3, max_replacements=2)
    # Frame 3 (raw missing) comes out exactly as raw frame 2, since its window is 3 copies.
    np.testing.assert_allclose(offline[3, 0], [3, 30, 0.5])
    # Literal number for frame 0: (W1 * 1 + 1 + W1 * 2) / (1 + 2 W1).
    assert offline[0, 0, 0] == pytest.approx(1.2740686, rel=1e-6)


def test_counter_limit_marks_whole_window_missing():
    # K = 3, r̄ = 2: two copies are allowed; the third consecutive miss wipes the window.
    points = one_joint([(1, 10, 1), (2, 20, 1), (3, 30, 1), None, None, None, (7, 70, 1), (8, 80, 1)])
    trace = [
        ([0, 0, 0], 0, "none"),
        ([0, 0, 1], 0, [0, 0, 1]),
        ([0, 1, 2], 0, [0, 1, 2]),
        ([1, 2, 2], 1, [1, 2, 2]),
        ([2, 2, 2], 2, [2, 2, 2]),
        ([None, None, None], 0, [None, None, None]),  # limit reached: wiped; frame 4 comes out missing
        ([6, 6, 6], 0, [6, 6, 6]),  # present after an all-missing window: back-filled; frame 5 = raw 6
        ([6, 6, 7], 0, [6, 6, 7]),
    ]
    offline = check_trace(points, trace, flushed=[[6, 7, 7]], window=3, max_replacements=2)
    np.testing.assert_array_equal(offline[4, 0], [0, 0, 0])  # r <= r̄ literally would have copied a third time
    np.testing.assert_allclose(offline[5, 0], [7, 70, 1])  # raw missing, filled back from frame 6


def test_back_fill_when_first_seen_at_newest_frame():
    # K = 5, r̄ = 7: missing in frames 0-3, first seen in frame 4 -> the 4 earlier slots get it.
    points = one_joint([None, None, None, None, (5, 50, 1), (6, 60, 1), (7, 70, 1)])
    empty = [None] * 5
    trace = [
        (empty, 0, "none"),
        (empty, 0, "none"),
        (empty, 0, empty),  # output frame 0: missing
        (empty, 0, empty),  # frame 1: missing (output before frame 4 arrived)
        ([4, 4, 4, 4, 4], 0, [4, 4, 4, 4, 4]),  # frame 2 (raw missing) = raw 4
        ([4, 4, 4, 4, 5], 0, [4, 4, 4, 4, 5]),  # frame 3 (raw missing), back-filled samples
        ([4, 4, 4, 5, 6], 0, [4, 4, 4, 5, 6]),
    ]
    offline = check_trace(
        points, trace, flushed=[[4, 4, 5, 6, 6], [4, 5, 6, 6, 6]], window=5, max_replacements=7
    )
    np.testing.assert_array_equal(offline[:2], 0.0)
    np.testing.assert_allclose(offline[2, 0], [5, 50, 1])
    expected_frame3 = (W2 * 5 + W1 * 5 + 5 + W1 * 5 + W2 * 6) / (1 + 2 * W1 + 2 * W2)
    assert offline[3, 0, 0] == pytest.approx(expected_frame3, rel=1e-6)


def test_counter_resets_after_a_present_frame():
    # K = 3, r̄ = 2. Miss at 3 (counter 1), present at 4 (reset), then misses at 5, 6, 7:
    # two fresh copies (5, 6) before the wipe at 7. Without the reset, 6 would wipe.
    points = one_joint([(1, 1, 1), (2, 2, 1), (3, 3, 1), None, (5, 5, 1), None, None, None, (9, 9, 1)])
    trace = [
        ([0, 0, 0], 0, "none"),
        ([0, 0, 1], 0, [0, 0, 1]),
        ([0, 1, 2], 0, [0, 1, 2]),
        ([1, 2, 2], 1, [1, 2, 2]),
        ([2, 2, 4], 0, [2, 2, 4]),  # present: counter back to 0
        ([2, 4, 4], 1, [2, 4, 4]),
        ([4, 4, 4], 2, [4, 4, 4]),  # output frame 5 = raw 4 (present only with the reset)
        ([None, None, None], 0, [None, None, None]),  # output frame 6 missing
        ([8, 8, 8], 0, [8, 8, 8]),
    ]
    offline = check_trace(points, trace, flushed=[[8, 8, 8]], window=3, max_replacements=2)
    np.testing.assert_allclose(offline[5, 0], [5, 5, 1])
    np.testing.assert_array_equal(offline[6, 0], 0.0)


def test_weights_renormalised_over_present_samples():
    # r̄ = 0: no replacement, so a window can be partly missing; K = 3.
    points = one_joint([(1, 10, 1), (2, 20, 1), None, (4, 40, 1), (5, 50, 1)])
    trace = [
        ([0, 0, 0], 0, "none"),
        ([0, 0, 1], 0, [0, 0, 1]),
        ([0, 1, None], 0, [0, 1, None]),  # frame 1 = (W1 * 1 + 2) / (W1 + 1)
        ([1, None, 3], 0, [1, None, 3]),  # frame 2: missing at the centre stays missing
        ([None, 3, 4], 0, [None, 3, 4]),  # frame 3 = (4 + W1 * 5) / (1 + W1)
    ]
    offline = check_trace(points, trace, flushed=[[3, 4, 4]], window=3, max_replacements=0)
    assert offline[1, 0, 0] == pytest.approx((W1 * 1 + 2) / (W1 + 1), rel=1e-6)
    assert offline[3, 0, 1] == pytest.approx((40 + W1 * 50) / (1 + W1), rel=1e-6)
    np.testing.assert_array_equal(offline[2, 0], 0.0)


def test_threshold_makes_low_confidence_missing():
    points = one_joint([(1, 1, 0.9), (2, 2, 0.9), (3, 3, 0.2), (4, 4, 0.9), (5, 5, 0.9)])
    low = filter_keypoints(points, window=3, max_replacements=0, threshold=0.3)
    np.testing.assert_array_equal(low[2, 0], 0.0)  # below threshold -> missing at the centre
    assert low[1, 0, 0] == pytest.approx((W1 * 1 + 2) / (W1 + 1), rel=1e-6)
    assert filter_keypoints(points, window=3, max_replacements=0, threshold=0.0)[2, 0, 2] > 0


# --------------------------------------------------------------------------- streaming == offline
@pytest.mark.parametrize("window", [3, 5, 7, 9])
@pytest.mark.parametrize("max_replacements", [0, 1, 2, 7])
def test_streaming_equals_offline_exactly(window, max_replacements):
    rng = np.random.default_rng(window * 100 + max_replacements)
    for frames in (1, 2, 3, 4, 11, 40):
        points = random_sequence(rng, frames, joints=9)
        threshold = float(rng.choice([0.0, 0.3]))
        kwargs = dict(window=window, max_replacements=max_replacements, sigma=float(rng.uniform(0.5, 2)),
                      threshold=threshold)
        offline = filter_keypoints(points, **kwargs)
        stream = SkeletonFilter(9, **kwargs)
        outputs = [stream.push(frame) for frame in points]
        half = (window - 1) // 2
        assert all(o is None for o in outputs[:half]) and all(o is not None for o in outputs[half:])
        outputs = [o for o in outputs if o is not None] + stream.flush()
        assert len(outputs) == frames == offline.shape[0]
        np.testing.assert_array_equal(np.stack(outputs), offline)
        assert offline.dtype == np.float32
        # after flush the filter is reset: a second stream gives the same result
        again = [stream.push(frame) for frame in points]
        np.testing.assert_array_equal(np.stack([o for o in again if o is not None] + stream.flush()), offline)


@pytest.mark.parametrize("window,max_replacements", [(3, 2), (5, 1), (7, 7), (7, 0)])
def test_matches_plain_python_reference(window, max_replacements):
    rng = np.random.default_rng(7 + window)
    points = random_sequence(rng, 37, joints=6)
    kwargs = dict(window=window, max_replacements=max_replacements, sigma=1.0, threshold=0.2)
    np.testing.assert_allclose(filter_keypoints(points, **kwargs), reference_filter(points, **kwargs), rtol=1e-6,
                               atol=1e-4)


def test_windows_all_or_nothing_when_replacements_allowed():
    # Consequence of the rules for r̄ >= 1 (see the module docstring).
    rng = np.random.default_rng(3)
    points = random_sequence(rng, 60, joints=12)
    stream = SkeletonFilter(12, window=7, max_replacements=3)
    for frame in points:
        stream.push(frame)
        present = stream.state()["present"]
        assert np.all(present.all(axis=0) | ~present.any(axis=0))


def test_missing_output_is_zero_and_presence_consistent():
    rng = np.random.default_rng(11)
    points = random_sequence(rng, 30, joints=8)
    output = filter_keypoints(points, threshold=0.3)
    present = present_mask(output, 0.3)
    np.testing.assert_array_equal(output[~present], 0.0)
    assert np.all(np.isfinite(output))
    assert np.all(output[present][:, 2] > 0.3)  # smoothed confidences stay above the threshold


def test_constant_and_linear_motion_preserved():
    frames = 20
    time = np.arange(frames, dtype=np.float32)
    points = np.zeros((frames, 2, 3), np.float32)
    points[:, 0] = [100.0, 200.0, 0.8]  # still joint
    points[:, 1, 0] = 10 + 3 * time  # linear motion, symmetric kernel keeps it in the interior
    points[:, 1, 1] = 50 - 2 * time
    points[:, 1, 2] = 1.0
    output = filter_keypoints(points, window=7)
    np.testing.assert_allclose(output[:, 0], points[:, 0], rtol=1e-6)
    np.testing.assert_allclose(output[3:-3, 1], points[3:-3, 1], rtol=1e-5)
    # At the edges the replicated frame pulls towards the first/last value.
    assert output[0, 1, 0] > points[0, 1, 0] and output[-1, 1, 0] < points[-1, 1, 0]


def test_empty_sequence_and_short_sequences():
    assert filter_keypoints(np.zeros((0, 4, 3))).shape == (0, 4, 3)
    stream = SkeletonFilter(4)
    assert stream.flush() == []
    single = np.array([[[5.0, 6.0, 1.0]] * 4], np.float32)
    np.testing.assert_allclose(filter_keypoints(single), single)


# --------------------------------------------------------------------------- body + hands
def test_filter_pose_and_stream_filter_agree():
    rng = np.random.default_rng(5)
    frames = 15
    sequence = PoseSequence(
        random_sequence(rng, frames, 25), random_sequence(rng, frames, 21), random_sequence(rng, frames, 21),
        fps=25.0, width=640, height=480, source="synthetic",
    )
    sequence = sequence.replace(pose_hand_left=random_sequence(rng, frames, 4), pose_hand_right=random_sequence(rng, frames, 4))
    fields = ("body", "hand_left", "hand_right", "pose_hand_left", "pose_hand_right")
    for follow in (True, False):
        filtered = filter_pose(sequence, hands_follow_wrist=follow, window=5, max_replacements=3)
        assert (filtered.fps, filtered.width, filtered.height, len(filtered)) == (25.0, 640, 480, frames)
        # The body and the pose model's hand points follow the paper's rules whatever `follow` is.
        np.testing.assert_array_equal(filtered.body, filter_keypoints(sequence.body, window=5, max_replacements=3))
        np.testing.assert_array_equal(filtered.pose_hand_left,
                                      filter_keypoints(sequence.pose_hand_left, window=5, max_replacements=3))
        paper_left = filter_keypoints(sequence.hand_left, window=5, max_replacements=3)
        assert np.array_equal(filtered.hand_left, paper_left) is (not follow)
        stream = PoseStreamFilter(hands_follow_wrist=follow, window=5, max_replacements=3)
        outputs = [stream.push(*frame) for frame in zip(*(getattr(sequence, name) for name in fields))]
        outputs = [o for o in outputs if o is not None] + stream.flush()
        assert len(outputs) == frames
        for part, name in enumerate(fields):
            np.testing.assert_array_equal(np.stack([o[part] for o in outputs]), getattr(filtered, name))


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs", [dict(window=4), dict(window=1), dict(window=7.0), dict(max_replacements=-1),
                                    dict(sigma=0.0), dict(threshold=float("nan"))])
def test_bad_parameters_raise(kwargs):
    with pytest.raises(ValueError, match="Received"):
        filter_keypoints(np.zeros((3, 2, 3)), **kwargs)
    with pytest.raises(ValueError, match="Received"):
        SkeletonFilter(2, **kwargs)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"\(T, J, 3\).*Received"):
        filter_keypoints(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        filter_keypoints(np.full((3, 2, 3), np.nan))
    stream = SkeletonFilter(2)
    with pytest.raises(ValueError, match=r"frame 0: expected shape \(2, 3\).*Received"):
        stream.push(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="PoseSequence"):
        filter_pose(np.zeros((3, 25, 3)))


def test_long_sequence_crosses_offline_chunks():
    rng = np.random.default_rng(9)
    points = random_sequence(rng, 2100, joints=2, burst=20)  # > 2 chunks of the offline smoothing
    offline = filter_keypoints(points, window=5, max_replacements=3)
    stream = SkeletonFilter(2, window=5, max_replacements=3)
    outputs = [o for o in (stream.push(frame) for frame in points) if o is not None] + stream.flush()
    np.testing.assert_array_equal(np.stack(outputs), offline)


# --------------------------------------------------------------------------- hands follow the wrist
def wrist_and_hand(frames, hand_missing=(), wrist_missing=(), offset=(5.0, -7.0)):
    """Joint 0 a wrist moving 10 px right and 4 px down per frame, joint 1 a hand point rigidly attached."""
    time = np.arange(frames, dtype=np.float32)
    points = np.zeros((frames, 2, 3), np.float32)
    points[:, 0] = np.stack([100 + 10 * time, 50 + 4 * time, np.full(frames, 0.9)], axis=1)
    points[:, 1, :2] = points[:, 0, :2] + np.asarray(offset, np.float32)
    points[:, 1, 2] = 0.8
    points[list(hand_missing), 1] = 0.0
    points[list(wrist_missing), 0] = 0.0
    return points


def test_held_hand_moves_with_the_wrist_hand_worked():
    # Hand missing at raw frames 4 and 5: window K=3, after raw frame 4 enters the newest
    # slot holds the copy of frame 3 moved by the wrist's motion 3 -> 4, i.e. (10, 4).
    points = wrist_and_hand(8, hand_missing=(4, 5))
    stream = SkeletonFilter(2, window=3, max_replacements=7, anchors=[-1, 0])
    for frame in points[:5]:
        stream.push(frame)
    state = stream.state()
    np.testing.assert_array_equal(state["values"][-1, 1], points[3, 1] + [10.0, 4.0, 0.0])
    assert state["counter"][1] == 1 and state["counter"][0] == 0
    # The paper's rule would hold the hand at frame 3's place.
    paper = SkeletonFilter(2, window=3, max_replacements=7)
    for frame in points[:5]:
        paper.push(frame)
    np.testing.assert_array_equal(paper.state()["values"][-1, 1], points[3, 1])


@pytest.mark.parametrize("missing", [(4, 5), (3, 4, 5, 6, 7, 8, 9), (0, 1, 2), (10, 11)])
def test_rigidly_attached_hand_is_unchanged_by_its_gaps(missing):
    # A hand that moves rigidly with the wrist: held and back-filled points land where the
    # hand really was, so the filtered hand equals the filtered complete track (gaps of
    # at most r̄ frames; the last case runs into the end and is held through the flush).
    complete = wrist_and_hand(12)
    gappy = wrist_and_hand(12, hand_missing=missing)
    kwargs = dict(window=7, max_replacements=7, anchors=[-1, 0])
    np.testing.assert_allclose(filter_keypoints(gappy, **kwargs), filter_keypoints(complete, **kwargs), rtol=0, atol=1e-4)
    # Without anchors (the paper's rules) the held hand lags behind the wrist.
    assert not np.allclose(filter_keypoints(gappy, window=7, max_replacements=7), filter_keypoints(complete, window=7))


def test_back_filled_hand_follows_the_wrist_backwards():
    # Seen first at raw frame 3 (window 5): frames 0..2 of the window are back-filled with
    # frame 3's hand moved by the wrist's displacement, i.e. the rigid hand's true places.
    points = wrist_and_hand(6, hand_missing=(0, 1, 2))
    stream = SkeletonFilter(2, window=5, max_replacements=7, anchors=[-1, 0])
    for frame in points[:4]:
        stream.push(frame)
    state = stream.state()
    # window after pushes: raw 0 (three times, edge replication), 1, 2, 3 -> slots hold raw 0, 0, 1, 2, 3
    expected = points[[0, 0, 1, 2, 3], 0, :2] + np.asarray((5.0, -7.0), np.float32)
    np.testing.assert_allclose(state["values"][:, 1, :2], expected, atol=1e-4)
    assert state["present"][:, 1].all()


def test_hand_is_dropped_when_the_wrist_motion_is_unknown():
    # No wrist at all: a missing hand frame is not held (its output is missing), where the
    # paper's rule copies it.
    points = wrist_and_hand(9, hand_missing=(4,), wrist_missing=range(9))
    followed = filter_keypoints(points, window=3, max_replacements=7, anchors=[-1, 0])
    paper = filter_keypoints(points, window=3, max_replacements=7)
    np.testing.assert_array_equal(followed[4, 1], 0.0)
    assert paper[4, 1, 2] > 0
    np.testing.assert_array_equal(followed[[0, 1, 2, 6, 7, 8]], paper[[0, 1, 2, 6, 7, 8]])
    # A back-fill with no wrist leaves the earlier slots missing too (a wrist back-filled
    # in the same step has not moved, so the hand is then back-filled in place).
    stream = SkeletonFilter(2, window=3, anchors=[-1, 0])
    points = wrist_and_hand(3, hand_missing=(0,), wrist_missing=range(3))
    for frame in points[:2]:
        stream.push(frame)
    assert stream.state()["present"][:, 1].tolist() == [False, False, True]


@pytest.mark.parametrize("window,max_replacements", [(3, 1), (5, 2), (7, 7), (7, 0)])
def test_streaming_equals_offline_with_anchors(window, max_replacements):
    rng = np.random.default_rng(window + 10 * max_replacements)
    anchors = np.array([-1, -1, 0, 0, 1, -1], np.int64)
    for frames in (1, 5, 33):
        points = random_sequence(rng, frames, joints=6)
        kwargs = dict(window=window, max_replacements=max_replacements, anchors=anchors)
        offline = filter_keypoints(points, **kwargs)
        stream = SkeletonFilter(6, **kwargs)
        outputs = [o for o in (stream.push(frame) for frame in points) if o is not None] + stream.flush()
        np.testing.assert_array_equal(np.stack(outputs), offline)
        # Anchors change only the followers: the anchors and the free joint are the paper's.
        np.testing.assert_array_equal(offline[:, [0, 1, 5]],
                                      filter_keypoints(points, window=window, max_replacements=max_replacements)[:, [0, 1, 5]])


@pytest.mark.parametrize("anchors", [[0, 1], [-1, 5], [-2, 0], [1, 0], [-1, 0, 0], [0.0, -1.0]])
def test_bad_anchors_raise(anchors):
    with pytest.raises(ValueError, match="anchors.*Received"):
        filter_keypoints(np.zeros((3, 2, 3), np.float32), anchors=anchors)
