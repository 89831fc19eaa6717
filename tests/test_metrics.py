"""Coverage metrics: c_X by first sample, its statistics, step sampling and quantile bands."""

import numpy as np
import pytest

from explorer.experiments.metrics import (
    MetricsError,
    common_distance_axis,
    coverage_bands,
    coverage_on_axis,
    coverage_statistics,
    distance_to_coverage,
)

D = [0.0, 0.02, 0.04, 0.06, 0.08]
C = [0.10, 0.50, 0.69, 0.70, 0.90]


def test_distance_to_coverage_is_the_first_sample_reaching_x():
    assert distance_to_coverage(D, C, 0.70) == pytest.approx(0.06)  # exactly at the level
    assert distance_to_coverage(D, C, 0.695) == pytest.approx(0.06)  # no interpolation
    assert distance_to_coverage(D, C, 0.10) == pytest.approx(0.0)
    assert distance_to_coverage(D, C, 0.95) is None
    # a coverage drop (map correction) does not undo an earlier crossing
    assert distance_to_coverage([0, 1, 2], [0.8, 0.6, 0.9], 0.7) == pytest.approx(0.0)


def test_statistics_over_runs_that_reach_the_level():
    traces = [([0.0, 1.0, 2.0], [0.1, 0.7, 0.8]),   # c70 = 1
              ([0.0, 2.0, 3.0], [0.1, 0.5, 0.75]),  # c70 = 3
              ([0.0, 5.0], [0.1, 0.6])]             # never
    s = coverage_statistics(traces, 0.7)
    assert (s.n_reached, s.n_runs) == (2, 3)
    assert s.mean == pytest.approx(2.0)
    assert s.std == pytest.approx(np.sqrt(2.0))  # sample std (ddof=1) of {1, 3}
    assert s.share == pytest.approx(2 / 3)
    one = coverage_statistics(traces[:1], 0.8)
    assert one.mean == pytest.approx(2.0) and np.isnan(one.std)
    none = coverage_statistics(traces, 0.99)
    assert none.n_reached == 0 and np.isnan(none.mean) and none.share == 0.0


def test_coverage_on_axis_holds_the_last_measurement():
    axis = [-0.01, 0.0, 0.01, 0.02, 0.079, 0.08, 1.0]
    np.testing.assert_allclose(coverage_on_axis(D, C, axis),
                               [0.0, 0.10, 0.10, 0.50, 0.70, 0.90, 0.90])


def test_bands_mean_and_quantiles():
    # 11 runs, run k has constant coverage k/10 from distance 0: at every axis point the
    # mean is 0.5 and the 10 % / 90 % quantiles are 0.1 / 0.9 (linear interpolation)
    traces = [([0.0, 0.5], [k / 10, k / 10]) for k in range(11)]
    axis = common_distance_axis(traces, 0.1)
    np.testing.assert_allclose(axis, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    b = coverage_bands(traces, axis)
    np.testing.assert_allclose(b.mean, 0.5)
    np.testing.assert_allclose(b.low, 0.1)
    np.testing.assert_allclose(b.high, 0.9)
    # a short run keeps its final coverage after it stopped
    b2 = coverage_bands([([0.0, 0.1], [0.2, 0.4]), ([0.0, 0.5], [0.0, 1.0])], [0.3, 0.5])
    np.testing.assert_allclose(b2.mean, [0.2, 0.7])


@pytest.mark.parametrize("distance, coverage, target, match", [
    ([0.0, 1.0], [0.1], 0.7, "equal-length"),
    ([0.0, np.nan], [0.1, 0.2], 0.7, "finite"),
    ([0.0, 1.0, 0.5], [0.1, 0.2, 0.3], 0.7, "non-decreasing"),
    ([0.0, 1.0], [0.1, 0.2], 70.0, "fraction"),
])
def test_bad_input_names_the_field(distance, coverage, target, match):
    with pytest.raises(MetricsError, match=match):
        distance_to_coverage(distance, coverage, target)
    with pytest.raises(MetricsError, match="quantiles"):
        coverage_bands([([0.0], [0.0])], [0.0], (0.9, 0.1))
