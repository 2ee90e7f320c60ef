"""Train / valid / test splits of own gestures (`records.assign_splits`): counts worked out by hand."""

import pytest

from stadnet_keras.data.records import VideoRecord, assign_splits, parse_holdout, split_method, split_summary


def _clips(per_class, subjects=None):
    """``per_class[c]`` clips of class ``c``; clip ``i`` of every class gets ``subjects[i]`` when given."""
    return [VideoRecord(f"{label}/{index}.mp4", label=label, subject=None if subjects is None else subjects[index])
            for label, count in enumerate(per_class) for index in range(count)]


def _per_class(records):
    table = {}
    for record in records:
        table.setdefault(record.label, {"train": 0, "valid": 0, "test": 0})[record.split] += 1
    return table


def test_clip_split_holds_out_the_rounded_fraction_of_each_class():
    # 10 clips: round(10 * 0.2) = 2 valid, 2 test; 5 clips: 1 and 1; 3 clips: 1 and 1 (one left to train)
    # 2 clips: test first (1), none left for valid; 1 clip: it trains
    records, text = assign_splits(_clips([10, 5, 3, 2, 1]), "clip", (0.2, 0.2), seed=7)
    assert _per_class(records) == {
        0: {"train": 6, "valid": 2, "test": 2}, 1: {"train": 3, "valid": 1, "test": 1},
        2: {"train": 1, "valid": 1, "test": 1}, 3: {"train": 1, "valid": 0, "test": 1},
        4: {"train": 1, "valid": 0, "test": 0},
    }
    assert "seed 7" in text and "valid 0.2, test 0.2" in text


def test_clip_split_is_reproducible_and_the_seed_changes_it():
    clips = _clips([8, 8])
    first, _ = assign_splits(clips, "clip", (0.25, 0.25), seed=7)
    again, _ = assign_splits(clips, "clip", (0.25, 0.25), seed=7)
    other, _ = assign_splits(clips, "clip", (0.25, 0.25), seed=8)
    assert [record.split for record in first] == [record.split for record in again]
    assert [record.split for record in first] != [record.split for record in other]
    assert _per_class(first) == _per_class(other) == {label: {"train": 4, "valid": 2, "test": 2} for label in (0, 1)}
    assert [record.video for record in first] == [record.video for record in clips]  # order and paths kept


def test_subject_split_keeps_every_person_on_one_side():
    subjects = ["s1", "s2", "s3", "s4", "s5"]
    records, text = assign_splits(_clips([5, 5, 5], subjects), "subject", (0.2, 0.2), seed=3)
    split_of_subject = {}
    for record in records:
        assert split_of_subject.setdefault(record.subject, record.split) == record.split
    # 5 subjects: round(5 * 0.2) = 1 for test, 1 for valid, 3 train; each subject has one clip per class
    assert sorted(split_of_subject.values()) == ["test", "train", "train", "train", "valid"]
    assert sorted(split_summary(records).items()) == [("test", 3), ("train", 9), ("valid", 3)]
    assert text.startswith("by subject (seed 3): train ")


def test_auto_uses_subjects_only_when_every_clip_has_one_and_there_are_enough():
    assert split_method(_clips([3, 3], ["a", "b", "c"]), "auto") == "subject"
    assert split_method(_clips([2, 2], ["a", "b"]), "auto") == "clip"  # 2 subjects cannot fill 3 splits
    assert split_method(_clips([2, 2], ["a", "b"]), "auto", (0.0, 0.3)) == "subject"  # no valid split asked for
    assert split_method(_clips([3, 3], ["a", None, "c"]), "auto") == "clip"
    assert split_method(_clips([3, 3]), "auto") == "clip"
    records, text = assign_splits(_clips([3, 3], ["a", "b", "c"]), "auto", seed=7)
    assert text.startswith("by subject")


def test_explicit_subject_split_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="needs a subject for every clip.*Received"):
        assign_splits(_clips([3], ["a", None, "b"]), "subject")
    with pytest.raises(ValueError, match="--split-by clip.*Received: subjects \\['a', 'b'\\]"):
        assign_splits(_clips([2, 2], ["a", "b"]), "subject")
    with pytest.raises(ValueError, match="--split-by must be one of"):
        assign_splits(_clips([2]), "random")


def test_none_puts_everything_in_train_and_unlabelled_clips_always_train():
    records, text = assign_splits(_clips([4]), "none")
    assert {record.split for record in records} == {"train"} and "--split-by none" in text
    records, _ = assign_splits(_clips([4]) + [VideoRecord("x.mp4", label=-1)], "clip", (0.25, 0.25))
    assert records[-1].split == "train"


@pytest.mark.parametrize("text, expected", [("0.2,0.2", (0.2, 0.2)), ("0,0.3", (0.0, 0.3)), ((0.1, 0.1), (0.1, 0.1))])
def test_parse_holdout(text, expected):
    assert parse_holdout(text) == expected


@pytest.mark.parametrize("text", ["0.2", "a,b", "0.5,0.5", "-0.1,0.2", "1,0"])
def test_parse_holdout_errors(text):
    with pytest.raises(ValueError, match="Received"):
        parse_holdout(text)
