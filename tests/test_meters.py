"""The one rate meter and the one timing summary: hand-worked timestamps and timings."""

import pytest

from stadnet_keras.meters import RateMeter, stats_line, timing_stats


def test_rate_over_every_timestamp_and_over_a_window():
    ticks = (0.0, 0.1, 0.2, 0.4)
    meters = {window: RateMeter(window=window) for window in (None, 3, 2)}
    for meter in meters.values():
        for moment in ticks:
            meter.tick(at=moment)
    assert meters[None].rate() == pytest.approx(3 / 0.4)  # 3 intervals in 0.4 s
    assert meters[3].rate() == pytest.approx(2 / 0.3)  # 0.1, 0.2, 0.4
    assert meters[2].rate() == pytest.approx(1 / 0.2)  # 0.2, 0.4
    assert all(meter.count == 4 for meter in meters.values())


def test_events_that_share_a_timestamp_count_each():
    whole, windowed = RateMeter(), RateMeter(window=3)
    for meter in (whole, windowed):
        meter.tick(3, at=1.0)
        assert meter.rate() is None  # three events, no time between them
        meter.tick(at=1.5)
    assert whole.count == 4 and whole.rate() == pytest.approx(3 / 0.5)
    assert windowed.rate() == pytest.approx(2 / 0.5)  # the window holds 1.0, 1.0, 1.5


def test_no_rate_before_two_timestamps_and_the_clock_stamps_ticks():
    now = {"t": 10.0}
    meter = RateMeter(window=5, clock=lambda: now["t"])
    assert meter.rate() is None
    meter.tick()
    assert meter.rate() is None
    meter.tick(0)  # nothing happened
    now["t"] = 10.25
    meter.tick()
    assert meter.count == 2 and meter.rate() == pytest.approx(4.0)
    with pytest.raises(ValueError, match="Received: 1"):
        RateMeter(window=1)


def test_timing_stats_hand_worked():
    stats = timing_stats([4.0, 1.0, 3.0, 2.0], percentiles=(10, 90))
    assert stats == pytest.approx({"median": 2.5, "p10": 1.3, "p90": 3.7, "mean": 2.5, "min": 1.0, "max": 4.0,
                                   "count": 4})
    assert list(stats) == ["median", "p10", "p90", "mean", "min", "max", "count"]
    stats = timing_stats(range(1, 21))  # p95 of 1..20: 1 + 0.95 * 19
    assert stats["p95"] == pytest.approx(19.05) and stats["median"] == 10.5 and stats["count"] == 20
    assert timing_stats([]) == {"median": None, "p95": None, "mean": None, "min": None, "max": None, "count": 0}


def test_stats_line():
    assert stats_line("pose", timing_stats([])) == f"  {'pose':24s} -"
    assert stats_line("in frames", timing_stats([2, 4]), "fr") == \
        f"  {'in frames':24s} median      3.0 fr   p95      3.9 fr   (n=2)"
