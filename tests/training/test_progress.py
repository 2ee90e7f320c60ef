"""What a person watching training sees: Keras verbosity by terminal, stage headings."""

import io

import pytest

from stadnet_keras.training.progress import PhaseHeadings, keras_verbosity, phase_heading


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_auto_is_a_bar_in_a_terminal_and_one_line_per_epoch_in_a_log():
    assert keras_verbosity("auto", _Terminal()) == 1
    assert keras_verbosity("auto", io.StringIO()) == 2
    assert [keras_verbosity(name) for name in ("bar", "epoch", "none")] == [1, 2, 0]
    assert [keras_verbosity(level) for level in (0, 1, 2)] == [0, 1, 2]
    for bad in ("loud", 3, True):
        with pytest.raises(ValueError, match="Received"):
            keras_verbosity(bad)


def test_headings_number_the_stages_that_have_epochs():
    bounds = [("pretrain", 0, 15), ("head", 15, 23), ("last_rnn", 23, 23), ("all", 23, 48)]
    lines = []
    headings = PhaseHeadings(bounds, describe=lambda model, phase: ["dynamic_fc"] if phase == "head" else [], log=lines.append)
    for phase in ("pretrain", "head", "all"):
        headings.set_phase(phase, 0)
        headings.on_train_begin()
    assert lines == [
        "== stage 1/3 pretrain: epochs 1-15 of 48 (15 epochs); trainable: nothing",
        "== stage 2/3 head: epochs 16-23 of 48 (8 epochs); trainable: dynamic_fc",
        "== stage 3/3 all: epochs 24-48 of 48 (25 epochs); trainable: nothing",
    ]
    assert phase_heading("all", 0, [("all", 0, 300)]) == "== stage 1/1 all: epochs 1-300 of 300 (300 epochs)"
