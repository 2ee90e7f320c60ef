"""The one progress home: Keras verbosity by terminal, counted-work bars, the stream's frame counter."""

import io

import pytest

from stadnet_keras.progress import PROGRESS_CHOICES, FrameCounter, keras_verbosity, progress_bar


class _Terminal(io.StringIO):
    def isatty(self):
        return True


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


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


def test_counter_in_a_log_writes_a_line_every_interval_with_the_windowed_rate():
    clock, log = _Clock(), io.StringIO()
    counter = FrameCounter(total=100, stream=log, log_interval=10.0, window=11, clock=clock)
    for frame in range(60):  # 5 frames per second for 12 s
        clock.now = frame * 0.2
        counter.update()
    assert log.getvalue().splitlines() == ["stream: frame 51/100 (51 %), 5.0 fps"]  # first due at 10 s (frame 51)
    counter.close()
    assert log.getvalue().splitlines()[-1] == "stream: frame 60/100 (60 %), 5.0 fps (end)"


def test_counter_in_a_terminal_rewrites_one_line_and_clears_it_for_other_output():
    clock, terminal = _Clock(), _Terminal()
    counter = FrameCounter(total=None, stream=terminal, interval=0.5, window=30, clock=clock)
    for frame in range(4):  # 2 frames per second, camera: no total
        clock.now = frame * 0.5
        counter.update()
    text = terminal.getvalue()
    assert "\n" not in text and text.endswith("\r\033[Kstream: frame 4, 2.0 fps")
    counter.clear()
    assert terminal.getvalue().endswith("\r\033[K") and not counter.on_screen
    assert FrameCounter(total=0).total is None and FrameCounter().fps() == 0.0


def test_counter_counts_frames_that_come_out_together():
    clock, log = _Clock(), io.StringIO()
    counter = FrameCounter(total=10, stream=log, window=4, clock=clock)
    for moment, frames in ((0.0, 1), (0.5, 0), (1.0, 3)):  # the filter's look-ahead: 3 frames at once
        clock.now = moment
        counter.update(frames)
    assert counter.frames == 4 and counter.fps() == pytest.approx(3.0)  # 0.0, 1.0, 1.0, 1.0: 3 intervals in 1 s
