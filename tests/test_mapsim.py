"""The map-domain simulator against the full IF simulator: seeded statistical tests on the same
scene (no clutter, which the map domain does not draw), and its key and input contracts."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import no_clutter_radar
from scipy import stats

from rotsim import expected, maps, mapsim, signal
from rotsim.config import RadarConfig
from rotsim.targets import Drone, Person, PointTarget, scene_scatterers

# 4 chirps: the chirp mean of |s + n| is then far from Gaussian (a Rayleigh mean of 4 has
# skewness 0.32), so the distribution test can tell the exact draw from the approximation
CFG = RadarConfig(frames=40, fov_deg=20.0, chirps=4)
SEEDS = 6


def _if_maps(mode: str) -> np.ndarray:
    radar = no_clutter_radar(CFG)
    # at antenna height: the map's slant range is then ground range minus the arm
    truth = PointTarget(10.05 + float(CFG.arm_m), 10.0, height_m=float(CFG.height_m), rcs_dbsm=0)
    scat = scene_scatterers([truth])
    out = []
    for seed in range(SEEDS):
        stream = signal.simulate(radar, scat, jax.random.key(seed), chunk=20, adc=False)
        out.append(maps.range_angle_map(stream, CFG, mode=mode).intensity.values)
    return np.stack(out)  # (seeds, rx, frames, bins)


def _domain_maps(mode: str, noise: str) -> np.ndarray:
    radar = no_clutter_radar(CFG)
    t = expected.MapTargets(range_m=10.05, angle_deg=10.0, rcs_dbsm=0.0)
    return np.stack(
        [
            mapsim.simulate_map(
                radar, t, jax.random.key(100 + s), mode=mode, noise=noise
            ).intensity.values
            for s in range(SEEDS)
        ]
    )


@pytest.fixture(scope="module")
def magnitude_maps():
    return _if_maps("magnitude"), _domain_maps("magnitude", "chirps")


def _model(mode: str):
    radar = no_clutter_radar(CFG)
    m = expected.expected_map(
        radar, expected.MapTargets(range_m=10.05, angle_deg=10.0, rcs_dbsm=0.0), mode=mode
    )
    return np.asarray(m.mean, float), np.asarray(m.variance, float)


def test_means_and_variances_agree_with_the_if_simulator(magnitude_maps):
    """Per pixel, the two simulators' means over 6 seeds x 4 receivers differ by no more than
    their noise (chi-square over every live pixel), and their variances match the model's."""
    if_maps, md_maps = magnitude_maps
    mean, var = _model("magnitude")
    live = var > 0
    n = SEEDS * CFG.rx
    a = if_maps.reshape(n, *mean.shape)
    b = md_maps.reshape(n, *mean.shape)
    diff = a.mean(0) - b.mean(0)
    chi2 = np.sum(diff[live] ** 2 / (2 * var[live] / n))
    p = int(live.sum())
    assert abs(chi2 / p - 1.0) < 5 * np.sqrt(2.0 / p), chi2 / p
    for name, x in (("if", a), ("map", b)):
        ratio = np.mean(x.var(0, ddof=1)[live] / var[live])
        # the mean of p sample variances of n - 1 dof: SD sqrt(2 / (n - 1) / p)
        assert abs(ratio - 1.0) < 5 * np.sqrt(2.0 / (n - 1) / p), (name, ratio)


def test_the_chirp_draw_has_the_if_maps_distribution_and_the_gaussian_does_not(magnitude_maps):
    """Two-sample Kolmogorov-Smirnov test of the standardised pixels (noise-only bins 30-40 and
    the target's bins 46-57): the exact draw passes, the Gaussian approximation fails."""
    if_maps, md_maps = magnitude_maps
    gauss = _domain_maps("magnitude", "gaussian")
    mean, var = _model("magnitude")
    cols = np.r_[30:40, 46:58]

    def z(x):
        return ((x[..., cols] - mean[:, cols]) / np.sqrt(var[:, cols])).ravel()

    assert stats.ks_2samp(z(if_maps), z(md_maps)).pvalue > 1e-3
    assert stats.ks_2samp(z(if_maps), z(gauss)).pvalue < 1e-6


def test_reference_mode_mean_agrees_with_the_if_simulator():
    """Reference maps (divided by the leakage peak): the two simulators' means agree."""
    a = _if_maps("reference").reshape(SEEDS * CFG.rx, CFG.frames, -1)
    b = _domain_maps("reference", "chirps").reshape(SEEDS * CFG.rx, CFG.frames, -1)
    mean, var = _model("reference")
    live = var > 0
    n = a.shape[0]
    chi2 = np.sum((a.mean(0) - b.mean(0))[live] ** 2 / (2 * var[live] / n))
    p = int(live.sum())
    assert abs(chi2 / p - 1.0) < 5 * np.sqrt(2.0 / p), chi2 / p
    assert np.all(b[:, :, ~live.any(0)] == 0.0)  # the zeroed near bins


def test_frames_and_receivers_have_their_own_keys_and_scatterers_draw_swerling():
    radar = signal.Radar(config=CFG)
    t = expected.MapTargets(range_m=10.05, angle_deg=10.0, rcs_dbsm=0.0)
    a = mapsim.simulate_map(radar, t, jax.random.key(1)).intensity.values
    b = mapsim.simulate_map(radar, t, jax.random.key(1)).intensity.values
    c = mapsim.simulate_map(radar, t, jax.random.key(2)).intensity.values
    np.testing.assert_array_equal(a, b)  # same key, same bits
    assert not np.allclose(a, c)
    assert not np.allclose(a[0], a[1])  # receivers independent
    # a Swerling I target's power changes from key to key (one factor per sweep)
    sw = scene_scatterers([PointTarget(12.0, 10.0, rcs_dbsm=10.0, swerling=1)])
    peaks = [
        mapsim.simulate_map(radar, sw, jax.random.key(k)).intensity.values.max() for k in range(3)
    ]
    assert np.ptp(peaks) > 0.1 * np.mean(peaks)


def test_bad_input_names_itself():
    radar = signal.Radar(config=CFG)
    t = expected.MapTargets(range_m=10.0, angle_deg=10.0, rcs_dbsm=0.0)
    with pytest.raises(ValueError, match="noise is 'poisson'"):
        mapsim.simulate_map(radar, t, jax.random.key(0), noise="poisson")
    with pytest.raises(ValueError, match="mode is 'db'"):
        mapsim.simulate_map(radar, t, jax.random.key(0), mode="db")
    with pytest.raises(TypeError, match="targets is a list"):
        mapsim.simulate_map(radar, [1, 2], jax.random.key(0))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="speckle is 'yes'"):
        mapsim.simulate_map(radar, t, jax.random.key(0), speckle="yes")  # type: ignore[arg-type]


# jitted: op by op, the first call compiles every primitive on its own (30 s against 3 s)
_coherent = jax.jit(expected.coherent_power, static_argnames=("mode",))
_summed = jax.jit(expected.scatterer_power, static_argnames=("mode",))


def test_one_scatterer_has_the_same_power_coherently_as_in_power():
    """A lone point scatterer: |a W|^2 whatever its phase, so the coherent sum is the power sum
    on every receiver."""
    radar = no_clutter_radar(CFG)
    scat = scene_scatterers([PointTarget(10.1, 10.0, rcs_dbsm=0.0, swerling=0)])
    gain = signal.scatterer_gains(scat, jax.random.key(3))
    coherent = np.asarray(_coherent(radar, scat, gain, mode="magnitude"))
    power = np.asarray(_summed(radar, scat, mode="magnitude"))
    assert coherent.shape == (CFG.rx, *power.shape)
    # float32: the sinc kernel against the angle-addition one, 1e-5 apart near the peak
    np.testing.assert_allclose(coherent, np.broadcast_to(power, coherent.shape), rtol=1e-4)


def test_speckle_follows_the_if_simulators_glint_and_the_power_sum_does_not():
    """A person and a drone (12 dBsm each, 7 m, 4 deg apart), one key: the IF simulator's map and
    the map-domain draw with ``speckle`` scatter about the coherent model by their noise alone
    (chi-square per strong pixel about 1), while the power sum of the same scatterers (each with
    its drawn power) is off by far more than the noise: the bodies' scatterers interfere."""
    radar = no_clutter_radar(CFG)
    scat = scene_scatterers(
        [Person(7.0, 10.0, rcs_dbsm=12.0), Drone(7.3, 6.0, height_m=1.0, rcs_dbsm=12.0)]
    )
    key = jax.random.key(0)
    stream = signal.simulate(radar, scat, key, chunk=20, adc=False)
    if_map = maps.range_angle_map(stream, CFG, mode="magnitude").intensity.values
    md_map = mapsim.simulate_map(radar, scat, key, mode="magnitude", speckle=True).intensity.values
    gain = signal.scatterer_gains(scat, key)
    coherent = _coherent(radar, scat, gain, mode="magnitude")
    summed = _summed(radar, scat, mode="magnitude", power_factor=jnp.abs(gain) ** 2)
    noise = np.asarray(expected.noise_power_per_bin(radar, mode="magnitude"))
    leak = np.asarray(expected.leakage_power(radar, "rect"))[
        np.asarray(expected.map_bins(CFG, "magnitude", None)[1])
    ]
    strong = np.asarray(coherent) - leak > 10.0 * noise  # signal 10 dB over a chirp's noise
    p = int(strong.sum())
    assert p > 500, p

    def chi2(x, model):
        m = expected.map_from_power(radar, model, mode="magnitude")
        mean = np.broadcast_to(np.asarray(m.mean), x.shape)
        var = np.broadcast_to(np.asarray(m.variance), x.shape)
        return float(np.sum((x - mean)[strong] ** 2 / var[strong]) / p)

    tol = 5.0 * np.sqrt(2.0 / p)
    for x in (if_map, md_map):
        assert abs(chi2(x, coherent) - 1.0) < tol, chi2(x, coherent)
    assert chi2(if_map, summed) > 10.0, chi2(if_map, summed)


def test_coherent_leakage_follows_the_if_simulators_beat_and_the_power_sum_does_not():
    """A faint point at the sweep's edge (-3 dBsm, 9 m, 0 deg; magnitude maps, no window), one
    key: on the pixels where the beat moves the mean by over half an SD, the IF map and the
    map-domain draw with ``leakage='coherent'`` scatter about the model with the beat by their
    noise alone (chi-square per pixel about 1), while about the power sum the IF map is off by
    more than its noise; a bad ``leakage`` is refused."""
    # the paper's 0.225 deg per frame and 128 chirps: how far the arm turns the echo's phase
    # over a frame's chirps sets how much of the beat is left in their mean
    cfg = RadarConfig(frames=80, fov_deg=18.0)
    radar = no_clutter_radar(cfg)
    t = expected.MapTargets(range_m=9.0, angle_deg=0.0, rcs_dbsm=-3.0)
    scat = expected.scatterers(cfg, t)
    key = jax.random.key(2)
    stream = signal.simulate(radar, scat, key, chunk=20, adc=False)
    if_map = maps.range_angle_map(stream, cfg, mode="magnitude").intensity.values
    md_map = mapsim.simulate_map(radar, t, key, mode="magnitude", leakage="coherent")
    gain = signal.scatterer_gains(scat, key)
    beat = np.asarray(expected.leakage_beat(radar, scat, gain, mode="magnitude"))
    summed = np.broadcast_to(np.asarray(_summed(radar, scat, mode="magnitude")), beat.shape)
    with_beat = expected.map_from_power(radar, summed + beat, mode="magnitude")
    without = expected.map_from_power(radar, summed, mode="magnitude")
    sd = np.sqrt(np.asarray(with_beat.variance))
    strong = np.abs(np.asarray(with_beat.mean) - np.asarray(without.mean)) > 0.5 * sd
    p = int(strong.sum())
    assert p > 100, p

    def chi2(x, m):
        return float(
            np.sum((x - np.asarray(m.mean))[strong] ** 2 / np.asarray(m.variance)[strong]) / p
        )

    tol = 5.0 * np.sqrt(2.0 / p)
    for x in (if_map, md_map.intensity.values):
        assert abs(chi2(x, with_beat) - 1.0) < tol, chi2(x, with_beat)
    assert chi2(if_map, without) > max(1.0 + 3.0 * tol, chi2(if_map, with_beat) + 1.0)
    with pytest.raises(ValueError, match="leakage is 'sum', expected one of"):
        mapsim.simulate_map(radar, t, key, leakage="sum")


def test_extended_targets_are_drawn_over_their_extent_and_quad_one_refuses_them():
    """An extent of 1.2 m is 5 x 5 scatterers over it (the same draw as those scatterers given
    directly), not a point at its centre; a point model of it raises, naming the extents."""
    radar = signal.Radar(config=CFG)
    t = expected.MapTargets(range_m=10.0, angle_deg=10.0, rcs_dbsm=0.0, range_extent_m=1.2)
    key = jax.random.key(4)
    a = mapsim.simulate_map(radar, t, key, noise="gaussian").intensity.values
    scat = expected.scatterers(CFG, t, quad=5)
    b = mapsim.simulate_map(radar, scat, key, noise="gaussian").intensity.values
    np.testing.assert_array_equal(a, b)
    point = expected.MapTargets(range_m=10.0, angle_deg=10.0, rcs_dbsm=0.0)
    c = mapsim.simulate_map(radar, point, key, noise="gaussian").intensity.values
    assert not np.allclose(a, c)
    # the same power as the point's, spread over 5 range cells 0.24 m apart (0.195 m bins):
    # the peak 3.7 times lower (5 for cells on bins; the bins' scalloping shares it)
    ext = np.asarray(expected.signal_power(radar, t, quad=5, leakage=False))
    one = np.asarray(expected.signal_power(radar, point, leakage=False))
    assert ext.sum() == pytest.approx(one.sum(), rel=0.02)
    assert 3.0 < one.max() / ext.max() < 5.0
    with pytest.raises(ValueError, match=r"non-zero extents \(range_extent_m \[1.2"):
        expected.expected_map(radar, t)
    with pytest.raises(ValueError, match="quad is 0"):
        expected.scatterers(CFG, t, quad=0)
