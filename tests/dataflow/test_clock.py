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
