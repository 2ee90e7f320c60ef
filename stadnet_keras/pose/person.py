"""Whom to follow when several people are in view: the ``person`` value, parsed and checked in one place.

A ``person`` is one of:

- a rule name: ``"center"`` (the default: the most central, largest upper body),
  ``"largest"``, ``"left"`` or ``"right"`` (leftmost / rightmost in the image);
- an integer ``n``: the ``n``-th person from the image's left, 0-based (``-1`` the
  rightmost);
- ``None`` (``--person none``): no choice asked for. MediaPipe then runs on the whole
  frame and follows whoever its own detector prefers; a pose file that lists several
  people per frame still needs one, and follows :data:`DEFAULT_PERSON`.

The same value goes from ``--person`` (:func:`check_person` parses the text) through
:class:`~stadnet_keras.inference.offline.Recognizer`, the preparation config and the
stream to every pose source: the person lock around a pose backend
(:mod:`stadnet_keras.pose.person_lock`) and every pose file reader
(:func:`stadnet_keras.pose.formats.read_pose`), where
:func:`stadnet_keras.pose.tracking.choose_person` applies it.

No Keras import in this module.
"""

from __future__ import annotations

from typing import Union

import numpy as np

#: The named person rules (an integer, the rank from the image's left, is the other kind).
PERSON_RULES = ("center", "largest", "left", "right")
#: The rule followed when none is given.
DEFAULT_PERSON = "center"
#: A person value: a rule of :data:`PERSON_RULES`, a rank from the image's left, or ``None`` (no choice).
Person = Union[str, int, None]


def check_person(person) -> str | int | None:
    """Parse and validate a person value (see the module docstring).

    Rule names are case-insensitive, ``"2"`` counts as 2, and ``None`` or ``"none"`` mean
    no choice.

    Args:
        person: a rule name, an integer (or its text), ``"none"`` or ``None``.

    Returns:
        The rule name in lower case, the integer, or ``None``.

    Raises:
        ValueError: anything else (a boolean included), in one line ending in ``Received: ...``.

    Example:
    >>> check_person("LEFT"), check_person("1"), check_person(-1), check_person("none")
    ('left', 1, -1, None)
    """
    if isinstance(person, (bool, np.bool_)):
        raise _invalid(person)
    if person is None:
        return None
    if isinstance(person, (int, np.integer)):
        return int(person)
    text = str(person).strip().lower()
    if text in PERSON_RULES:
        return text
    if text == "none":
        return None
    try:
        return int(text)
    except ValueError:
        raise _invalid(person) from None


def _invalid(person) -> ValueError:
    return ValueError(
        f"`person` must be one of {', '.join(PERSON_RULES)} or an integer (rank from the image's left, "
        f"0-based), or none. Received: person={person!r}"
    )


def person_rule(person) -> str | int:
    """The rule a chooser applies for ``person``: :data:`DEFAULT_PERSON` when no choice was asked for.

    Example:
    >>> person_rule(None), person_rule(0), person_rule("Right")
    ('center', 0, 'right')
    """
    rule = check_person(person)
    return DEFAULT_PERSON if rule is None else rule


__all__ = ["DEFAULT_PERSON", "PERSON_RULES", "Person", "check_person", "person_rule"]
