"""The Cramer-Rao bound: its Fisher information against finite differences, and its scaling."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import crb
from rotsim import expected
from rotsim.config import RadarConfig
from rotsim.signal import Radar

CFG = RadarConfig(frames=60, fov_deg=30.0, chirps=16)


def test_fisher_information_against_finite_differences(x64):
    radar = Radar(config=CFG)
    targets = expected.MapTargets(range_m=[8.1, 9.3], angle_deg=[12.0, 20.0], rcs_dbsm=[-5.0, 0.0])
    got = crb.cramer_rao(radar, targets)
    theta = np.array([[8.1, 12.0, -5.0], [9.3, 20.0, 0.0]])

    def model(th):
        m = expected.expected_map(
            radar,
            expected.MapTargets(range_m=th[:, 0], angle_deg=th[:, 1], rcs_dbsm=th[:, 2]),
        )
        return np.asarray(m.mean).ravel(), np.asarray(m.variance).ravel() / CFG.rx

    mean, var = model(theta)
    live = var > 0
    cols_m, cols_v = [], []
    for i in range(theta.size):
        h = 1e-5 * max(1.0, abs(theta.flat[i]))
        up, dn = theta.copy(), theta.copy()
        up.flat[i] += h
        dn.flat[i] -= h
        (mu, vu), (md, vd) = model(up), model(dn)
        cols_m.append((mu - md)[live] / (2 * h))
        cols_v.append((vu - vd)[live] / (2 * h))
    jm, jv, v = np.stack(cols_m, 1), np.stack(cols_v, 1), var[live]
    fisher = (jm / v[:, None]).T @ jm + (jv / (2 * v[:, None] ** 2)).T @ jv
    np.testing.assert_allclose(got["fisher"], fisher, rtol=1e-4, atol=1e-8 * np.abs(fisher).max())
    sd = np.sqrt(np.diag(np.linalg.inv(fisher))).reshape(2, 3)
    np.testing.assert_allclose(got["range_m"], sd[:, 0], rtol=1e-4)
    np.testing.assert_allclose(got["angle_deg"], sd[:, 1], rtol=1e-4)


def test_bound_falls_as_one_over_root_receivers_and_grows_with_range():
    radar = Radar(config=CFG)
    t = expected.MapTargets(range_m=8.1, angle_deg=15.0, rcs_dbsm=0.0)
    one, four = crb.cramer_rao(radar, t, rx=1), crb.cramer_rao(radar, t, rx=4)
    # the mean's information grows with the receivers averaged; the variance's (small) does not
    assert four["angle_deg"][0] / one["angle_deg"][0] == pytest.approx(0.5, rel=0.03)
    far = crb.cramer_rao(radar, expected.MapTargets(range_m=16.1, angle_deg=15.0, rcs_dbsm=0.0))
    assert far["angle_deg"][0] > 2 * four["angle_deg"][0]  # R^-4: 12 dB less signal
    with pytest.raises(ValueError, match="rx is 0"):
        crb.cramer_rao(radar, t, rx=0)
