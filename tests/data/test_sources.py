"""The data sources of ``stadnet prepare`` as a library call: plain parameters, one-line errors."""

import pytest

from stadnet_keras.data.sources import load_video_source


def test_isogd_classes_and_selection(synth_set):
    records, names, description = load_video_source("isogd", synth_set.root, classes="4,2", only_splits=["train"])
    assert names == ["4", "2"] and {record.split for record in records} == {"train"}
    assert description["kind"] == "isogd" and description["classes"] == ["4", "2"]
    assert description["only_splits"] == ["train"] and description["split"] == "official"
    assert {record.label for record in records} <= {-1, 0, 1}  # other classes: unknown_label when prepared


def test_bad_parameters_are_one_line_errors(synth_set):
    with pytest.raises(ValueError, match="Received: 'folders'"):
        load_video_source("folders", synth_set.root)
    with pytest.raises(ValueError, match="Received: 'random'"):
        load_video_source("isogd", synth_set.root, split="random")
    with pytest.raises(ValueError, match=r"labels 1\.\.249\. Received: \['x'\]"):
        load_video_source("isogd", synth_set.root, classes="x,2")
