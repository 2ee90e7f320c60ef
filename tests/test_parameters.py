"""The pipeline's parameters, stated once, and the two checks made on the crop side."""

import inspect

import pytest

from stadnet_keras import clip, hands, parameters
from stadnet_keras.config import ModelConfig, PreparationConfig, StaDNetConfig, load_config
from stadnet_keras.data import sequences
from stadnet_keras.data.prepare_embed import check_embed_crop_size
from stadnet_keras.parameters import CROP_SIZE, MIN_CROP_SIZE, SEQUENCE_LENGTH, check_crop_side, check_crop_size


def _default(function, name):
    return inspect.signature(function).parameters[name].default


def test_the_values_are_the_papers_and_the_released_codes():
    assert (CROP_SIZE, MIN_CROP_SIZE, SEQUENCE_LENGTH) == (224, 75, 40)
    assert (parameters.EMBEDDING_DIM, parameters.POSE_DIM, parameters.FUSION_DROPOUT) == (1024, 129, 0.85)


def test_every_stage_and_the_config_read_them():
    assert (PreparationConfig().crop_size, PreparationConfig().sequence_length) == (CROP_SIZE, SEQUENCE_LENGTH)
    assert ModelConfig().sequence_length == SEQUENCE_LENGTH and ModelConfig().rnn_units == parameters.RNN_UNITS
    assert _default(hands.crop_hands, "size") == _default(hands.crop_matrices, "size") == CROP_SIZE
    assert _default(clip.video_features, "size") == CROP_SIZE
    for function in (sequences.sequence_window, sequences.pad_or_trim, sequences.valid_mask):
        assert _default(function, "sequence_length") == SEQUENCE_LENGTH
    assert sequences.SEQUENCE_LENGTH == SEQUENCE_LENGTH  # still importable from the data stage


def test_the_config_range_of_both_crop_keys_is_inception_v3s_minimum():
    for key in ("prepare.crop_size", "static_detector.input_size"):
        load_config(None, [f"{key}={MIN_CROP_SIZE}"])
        with pytest.raises(ValueError, match=rf"{key} must be an integer >= {MIN_CROP_SIZE} \(Inception V3's minimum"):
            load_config(None, [f"{key}={MIN_CROP_SIZE - 1}"])
    assert StaDNetConfig().prepare.crop_size == CROP_SIZE


@pytest.mark.parametrize("size, expected", [(75, 75), (96.0, 96), (224, 224)])
def test_check_crop_side_accepts_whole_sides_of_at_least_75(size, expected):
    assert check_crop_side(size) == expected and isinstance(check_crop_side(size), int)


@pytest.mark.parametrize("size", [74, 0, -75, 75.5, True])
def test_check_crop_side_refuses_smaller_or_fractional_sides(size):
    with pytest.raises(ValueError) as error:
        check_crop_side(size, "crop_size")
    message = str(error.value)
    assert message.startswith("`crop_size` must be a whole number of at least 75 pixels (Inception V3's smallest input)")
    assert message.endswith(f"Received: crop_size={size}") and "\n" not in message


def test_check_crop_size_names_both_values_and_the_fix():
    check_crop_size(75, "f.h5", 75, "--input-size", "unused")
    with pytest.raises(ValueError) as error:
        check_crop_size(75, "f.h5", 224, "--input-size", "leave --input-size unset")
    message = str(error.value)
    assert "f.h5: 75-px" in message and "--input-size: 224 px" in message and "leave --input-size unset" in message
    assert message.endswith("Received: crop size 75, detector input 224") and "\n" not in message


def test_prepare_embed_says_it_in_the_same_words():
    class Detector:  # what the check reads of a loaded detector
        input_shape = (None, 96, 96, 3)

    check_embed_crop_size(96, Detector(), "static.keras")
    with pytest.raises(ValueError) as error:
        check_embed_crop_size(80, Detector(), "static.keras")
    assert str(error.value) == (
        "prepare (--size / prepare.crop_size): 80-px hand crops; the detector static.keras: 96 px (crops are never "
        "resized silently); give --size 96 (or --set prepare.crop_size=96). Received: crop size 80, detector input 96")
