"""The one trajectory resampler (``analysis.trajectory.resample``), used by flight
reports and by SITL."""

from __future__ import annotations

import numpy as np

from swarm_agent.analysis.trajectory import resample


def test_linear_between_samples_nan_outside_and_in_long_gaps() -> None:
    t = np.array([0.0, 0.1, 0.2, 2.0, 2.1])
    values = np.column_stack((t * 10, -t))
    at = np.array([-0.1, 0.0, 0.05, 0.2, 1.0, 2.05, 2.1 + 5e-10, 2.2])
    out = resample(at, t, values, max_gap_s=1.0)
    assert out.shape == (8, 2)
    np.testing.assert_allclose(out[[1, 2, 3, 5, 6], 0], [0.0, 0.5, 2.0, 20.5, 21.0])
    np.testing.assert_allclose(out[2, 1], -0.05)
    assert np.isnan(out[[0, 4, 7]]).all()  # before, inside the 1.8 s gap, after
    bridged = resample(at, t, values, max_gap_s=2.0)
    np.testing.assert_allclose(bridged[4], [10.0, -1.0])


def test_one_sample_or_none() -> None:
    at = np.array([0.0, 1.0])
    one = resample(at, np.array([1.0]), np.array([[3.0, 4.0]]))
    assert np.isnan(one[0]).all() and list(one[1]) == [3.0, 4.0]
    assert np.isnan(resample(at, np.array([]), np.empty((0, 2)))).all()
