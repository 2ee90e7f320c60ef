"""The one progress home: Keras verbosity by terminal, counted-work bars."""

import io

import pytest

from stadnet_keras.progress import PROGRESS_CHOICES, keras_verbosity, progress_bar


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


def test_the_progress_choices_table_is_one_object_everywhere():
    from stadnet_keras.commands import options

    assert options.PROGRESS_CHOICES is PROGRESS_CHOICES
    assert set(PROGRESS_CHOICES) == {"auto", "bar", "epoch", "none"}


def test_a_bar_in_a_log_writes_whole_lines_from_the_resumed_count():
    log = io.StringIO()
    bar = progress_bar(total=5, initial=2, unit="video", desc="embed", stream=log, log_interval=0.0)
    for _ in range(3):
        bar.update(1)
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and log.getvalue().endswith("\n")
    assert lines[0].startswith("embed:  40%") and "2/5" in lines[0]  # resumed at 2 of 5
    assert lines[-1].startswith("embed: 100%") and "5/5" in lines[-1] and "video/s" in lines[-1]


def test_a_bar_in_a_terminal_is_redrawn_in_place_and_an_off_bar_prints_nothing():
    terminal = _Terminal()
    with progress_bar(total=4, desc="synth", stream=terminal) as bar:
        bar.update(4)
    assert terminal.getvalue().startswith("\r") and "4/4" in terminal.getvalue()
    silent = io.StringIO()
    assert list(progress_bar(range(3), desc="synth", enabled=False, stream=silent)) == [0, 1, 2]
    assert silent.getvalue() == ""
