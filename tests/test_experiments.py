"""The analysis functions of experiments/ that feed docs and closing notes."""

import numpy as np
import pytest

from experiments.floor_fit import range_correlation


@pytest.mark.parametrize("width", [1, 5])
def test_range_correlation_measures_a_known_smear(width):
    # white noise on 0.2 m bins, smeared by a boxcar of `width` bins: the autocorrelation is a
    # triangle reaching 0 at `width` bins and 0.5 at width / 2 bins
    rs = np.random.default_rng(0)
    d = 0.2
    rng = np.arange(400) * d
    ang = np.arange(300) * 0.5
    x = rs.standard_normal((ang.size, rng.size + width))
    v = np.stack([np.convolve(row, np.ones(width), mode="valid")[: rng.size] for row in x])
    c = range_correlation(rng, ang, v, range_band=(5, 75), angle_band=(0, 150))
    assert c["pixel_m"] == pytest.approx(d)
    assert c["zero_m"] == pytest.approx(width * d, abs=0.25 * d)
    assert c["half_m"] == pytest.approx(width * d / 2, abs=0.25 * d)
