"""The ``person`` value (stadnet_keras.pose.person): one parser, one default, one name in every signature."""

import inspect

import numpy as np
import pytest

from stadnet_keras.pose.person import DEFAULT_PERSON, PERSON_RULES, check_person, person_rule


def test_every_spelling_parses_to_one_value():
    assert [check_person(value) for value in ("Center", " LEFT ", "largest", "right")] == ["center", "left", "largest", "right"]
    assert [check_person(value) for value in ("0", " 2 ", -1, np.int64(3))] == [0, 2, -1, 3]
    assert check_person(None) is None and check_person("NONE") is None
    assert person_rule(None) == DEFAULT_PERSON == "center" and person_rule("0") == 0
    assert set(PERSON_RULES) == {"center", "largest", "left", "right"}


@pytest.mark.parametrize("bad", ["middle", "", "1.5", 1.5, True, np.bool_(True), [0]])
def test_anything_else_is_a_one_line_error(bad):
    with pytest.raises(ValueError) as error:
        check_person(bad)
    message = str(error.value)
    assert "\n" not in message and message.endswith(f"Received: person={bad!r}")


def test_every_pose_source_takes_person_with_the_same_default():
    from stadnet_keras.inference.offline import Recognizer
    from stadnet_keras.pose.backends import get_backend
    from stadnet_keras.pose.formats import read_pose
    from stadnet_keras.pose.openpose import read_openpose_dir
    from stadnet_keras.pose.people import sequence_from_people
    from stadnet_keras.pose.person_lock import PersonLock
    from stadnet_keras.pose.poseformat import read_pose_file
    from stadnet_keras.pose.tracking import choose_person, track_person
    from stadnet_keras.pose.wholebody import read_mmpose

    for function in (read_pose, read_openpose_dir, read_mmpose, read_pose_file, sequence_from_people, track_person,
                     choose_person, get_backend, PersonLock, Recognizer, Recognizer.from_run):
        parameters = inspect.signature(function).parameters
        assert parameters["person"].default == DEFAULT_PERSON and "choose" not in parameters, function
