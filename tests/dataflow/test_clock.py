"""The clock's lateness histograms."""

import pytest

from dataflow.clock import Clock, Lateness


def test_lateness_quantiles_are_the_upper_edges_of_10_us_bins():
    h = Lateness()
    for us in range(1000):                 # 0 .. 999 us, one each
        h.add(us * 1000)
    assert h.count == 1000 and h.max_ns == 999_000
    assert h.quantile_ms(0.5) == pytest.approx(0.50)    # 500th value (499 us) is in bin [490, 500) us
    assert h.quantile_ms(0.99) == pytest.approx(0.99)
    assert h.quantile_ms(0.999) == pytest.approx(0.999)  # the last bin's edge is capped by the max
    h.add(-5)                               # a tick released early counts as 0 late
    assert h.bins[0] == 11


def test_an_empty_histogram_and_a_sim_clock_report_nothing():
    assert Lateness().summary()["p999_ms"] == 0.0
    assert Clock("sim", 5_000_000, 10).lateness() == {}


def test_a_tick_overruns_when_its_processes_completed_it_after_the_next_release():
    # realtime at 5 ms: tick k is released at start + 5k ms, and overruns when it is completed
    # after start + 5(k + 1) ms; the times are the processes' own (done_ns), not the caller's now
    ms = 1_000_000
    c = Clock("realtime", 5 * ms, 10)
    c.start()
    t0 = c.start_ns
    done = {0: t0 + 4 * ms, 1: t0 + 10 * ms + 7, 2: t0 + 14 * ms}   # tick 1 is 7 ns late
    assert c.completed(2, done.__getitem__) == [(1, 7)]
    assert c.overruns.count == 1 and c.overruns.worst_ns == 7
    assert c.response.count == 3 and c.response.max_ns == 5 * ms + 7   # tick 1: released at 5 ms
    assert c.completed(2, done.__getitem__) == []                      # each tick is counted once
