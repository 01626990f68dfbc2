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


def test_deflection_is_the_chi_square_of_each_target_against_the_rest():
    """Two points: each one's deflection recomputed from expected_map with and without it."""
    radar = Radar(config=CFG)
    pts = expected.MapTargets(range_m=[8.1, 9.3], angle_deg=[12.0, 20.0], rcs_dbsm=[-5.0, 0.0])
    got = crb.deflection(
        radar,
        [
            expected.scatterers(CFG, expected.MapTargets(8.1, 12.0, -5.0)),
            expected.scatterers(CFG, expected.MapTargets(9.3, 20.0, 0.0)),
        ],
    )
    both = expected.expected_map(radar, pts)
    for i, other in enumerate([(9.3, 20.0, 0.0), (8.1, 12.0, -5.0)]):
        alone = expected.expected_map(radar, expected.MapTargets(*other))
        var = np.asarray(alone.variance) / CFG.rx
        live = var > 0
        d = np.asarray(both.mean) - np.asarray(alone.mean)
        want = np.sqrt(np.sum(d[live] ** 2 / var[live]))
        assert got[i] == pytest.approx(want, rel=1e-4)
    with_bg = crb.deflection(
        radar, [expected.scatterers(CFG, expected.MapTargets(8.1, 12.0, -5.0))], background=True
    )
    alone = crb.deflection(radar, [expected.scatterers(CFG, expected.MapTargets(8.1, 12.0, -5.0))])
    assert with_bg[0] == pytest.approx(alone[0] / np.sqrt(2.0), rel=1e-6)


@pytest.mark.parametrize("swerling", [0, 1, 3])
def test_detection_probability_against_seeded_draws(swerling):
    """P(d X + N(0, 1) >= z) from 200,000 seeded draws of X (``signal.swerling_factors``:
    Exp(1), a Swerling I body's power law, and Gamma(2)/2) within 4 standard errors, at three
    deflections."""
    import jax

    from rotsim.signal import swerling_factors

    n = 200_000
    x = np.asarray(swerling_factors(jax.random.key(7), np.full(n, swerling)), dtype=np.float64)
    noise = np.random.default_rng(8).standard_normal(n)
    d = np.array([3.0, 6.0, 15.0])
    got = crb.detection_probability(d, z=5.0, swerling=swerling)
    for di, p in zip(d, got, strict=True):
        mc = float(np.mean(di * x + noise >= 5.0))
        assert abs(p - mc) < 4.0 * np.sqrt(p * (1 - p) / n) + 1e-4, (swerling, di, p, mc)
    if swerling == 1:  # noise-free limit: exp(-z / d)
        assert crb.detection_probability(200.0, z=5.0, swerling=1) == pytest.approx(
            np.exp(-5.0 / 200.0), abs=1e-3
        )


def test_detection_bad_input_is_named():
    with pytest.raises(ValueError, match="swerling is 2"):
        crb.detection_probability(5.0, swerling=2)
    with pytest.raises(ValueError, match=r"d holds \[-1.\]"):
        crb.detection_probability([-1.0, 2.0])
    with pytest.raises(ValueError, match="rx is 0"):
        crb.deflection(Radar(config=CFG), [], rx=0)


def test_the_reference_maps_peak_without_leakage_is_the_noise_s_largest_bin():
    """The authors' per-chirp maximum of ``|FFT|`` (``expected.leakage_peak``): the leakage
    tone's largest bin where it stands over the noise; without leakage, the mean largest of the
    n noise bins, n x floor x H_n (the largest of n exponential powers has mean H_n times
    theirs; checked on 4000 seeded chirps), so that a map without leakage has a finite
    normalisation and its targets a finite deflection."""
    from rotsim.signal import Leakage

    n = CFG.samples
    harmonic = np.sum(1.0 / np.arange(1, n + 1))
    leaky = Radar(config=CFG)
    quiet = Radar(config=CFG, leakage=Leakage(power_dbm=-np.inf))
    tone = np.max(np.asarray(expected.leakage_power(leaky, "rect")))
    assert float(expected.leakage_peak(leaky)) ** 2 == pytest.approx(tone, rel=1e-5)
    floor = float(np.max(np.asarray(expected.noise_floor(quiet))))
    assert float(expected.leakage_peak(quiet)) ** 2 == pytest.approx(n * floor * harmonic, rel=1e-5)
    rng = np.random.default_rng(3)
    z = (rng.standard_normal((4000, n)) + 1j * rng.standard_normal((4000, n))) / np.sqrt(2.0)
    peaks = np.max(np.abs(np.fft.fft(z, axis=1)) ** 2, axis=1) / n  # unit power per sample
    assert abs(peaks.mean() - harmonic) < 4 * peaks.std() / np.sqrt(len(peaks))
    got = crb.deflection(quiet, [expected.scatterers(CFG, expected.MapTargets(8.1, 12.0, -5.0))])
    assert np.isfinite(got[0]) and got[0] > 0
