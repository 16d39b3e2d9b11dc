"""LatenessHistogram: quantiles to one bin, the maximum exactly, bad input refused."""

import pytest

from jem_dynamics_sim.cycle_stats import LatenessHistogram


def test_quantiles_are_bin_upper_edges_and_max_is_exact():
    h = LatenessHistogram(bin_us=10.0, range_us=1000.0)
    for _ in range(98):
        h.add(5_000)  # 5 us
    h.add(123_456)  # 123.456 us
    h.add(700_000)  # 700 us
    assert h.count == 100
    assert h.quantile_us(0.5) == pytest.approx(10.0)
    assert h.quantile_us(0.99) == pytest.approx(130.0)
    assert h.quantile_us(1.0) == pytest.approx(700.0)
    assert h.max_us == pytest.approx(700.0)


def test_overflow_bin_reports_the_maximum_and_negative_counts_as_zero():
    h = LatenessHistogram(bin_us=10.0, range_us=100.0)
    h.add(-3_000)
    h.add(5_000_000)  # 5 ms, beyond the range
    assert h.quantile_us(0.0) == pytest.approx(10.0)  # upper edge of the first bin
    assert h.quantile_us(1.0) == pytest.approx(5000.0)


def test_empty_and_bad_arguments():
    h = LatenessHistogram()
    assert h.quantile_us(0.99) == 0.0
    with pytest.raises(ValueError, match="quantile"):
        h.quantile_us(1.5)
    with pytest.raises(ValueError, match="bin_us"):
        LatenessHistogram(bin_us=0.0)
