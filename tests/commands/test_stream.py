"""`stadnet stream`'s frame counter: frame i/N and the current rate, rewritten in a terminal, a line now and then in a log."""

import io

from stadnet_keras.commands.stream import FrameCounter


class _Terminal(io.StringIO):
    def isatty(self):
        return True


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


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
