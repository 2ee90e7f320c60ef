"""What a person watching training sees: stage headings (Keras verbosity: tests/test_progress.py)."""

from stadnet_keras.progress import PROGRESS_CHOICES, keras_verbosity
from stadnet_keras.training.progress import PhaseHeadings, phase_heading
from stadnet_keras.training import progress as training_progress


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


def test_training_reads_the_one_progress_table():
    assert training_progress.PROGRESS_CHOICES is PROGRESS_CHOICES and training_progress.keras_verbosity is keras_verbosity
