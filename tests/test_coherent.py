"""The coherent detector (estimators.coherent): its threshold against the Gamma tail's closed
form, the range between bins against the window's own FFT and its Cramer-Rao bound over noise
draws, a point the magnitude map cannot detect found beside a known strong one over seeds,
noise alone, and the refusals."""

from __future__ import annotations

import doctest
import math
from typing import Any

import jax
import numpy as np
import pandas as pd
import pytest
from helpers import SECTOR_CFG, profile_map, sector_radar

from estimators import aperture, coherent, crb
from rotsim import echoes, maps, signal
from rotsim.config import RadarConfig
from rotsim.targets import Car, PointTarget, scene_scatterers

# the focus tests' sweep: 60 deg at the paper's 0.225 deg per frame, 16 chirps a frame
CFG = SECTOR_CFG
RADAR = sector_radar()


def sweep_map(targets, key, *, empty=False, noise_tag=7):
    """A sweep of the targets; ``empty``: the same site (its clutter) without them, with
    fresh noise from ``fold_in(key, noise_tag)``."""
    noise = jax.random.fold_in(key, noise_tag) if empty else None
    return profile_map(RADAR, targets, key, noise_key=noise, empty=empty)


def test_threshold_is_the_gamma_tail():
    """For an integer shape k, Gamma(k)'s tail is the Poisson sum ``e^-t sum_{i<k} t^i / i!``:
    the threshold puts exactly ``pfa / cells`` there."""
    for rx, cells, pfa in ((4, 1.0, 1e-3), (4, 7835.0, 0.01), (2, 100.0, 0.05), (1, 10.0, 0.1)):
        t = coherent.threshold(rx, cells, pfa)
        tail = math.exp(-t) * sum(t**i / math.factorial(i) for i in range(rx))
        assert tail == pytest.approx(pfa / cells, rel=1e-9)
    for bad, msg in (
        ((0, 1.0, 0.01), "rx is 0"),
        ((4, 0.5, 0.01), "cells is 0.5"),
        ((4, 10.0, 1.0), "pfa is 1.0"),
    ):
        with pytest.raises(ValueError, match=msg):
            coherent.threshold(*bad)


def test_noise_passes_the_threshold_in_at_most_pfa_of_the_maps():
    """White noise as the IF of 100 maps of a 30-deg sweep (seeded), detected with ``pfa =
    0.2``: at most 20 of the maps hold a detection (Bonferroni over every cell tested;
    counting one cell per focus width instead let about 30% through)."""
    cfg = RadarConfig(start_deg=75.0, fov_deg=30.0, frames=133, chirps=4)
    radar = signal.with_config(signal.Radar(), cfg)
    rng = np.random.default_rng(8)
    shape = (cfg.frames, cfg.chirps, cfg.rx, cfg.samples)
    passed = 0
    for _ in range(100):
        acc = maps.MapAccumulator(cfg, profiles=True)
        acc.add(0, (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) * 30.0)
        found = coherent.detect_coherent(acc.finish(), radar=radar, pfa=0.2)
        passed += int(len(found) > 0)
    assert passed <= 20, passed


def _tone_bins(delta, amplitude, rng=None, sigma=0.0):
    """A tone at bin 40 + delta, Hann-windowed and transformed by numpy's FFT (the map's
    normalisation: a tone of amplitude A gives A at its bin), the 7 bins about bin 40, with
    white complex noise of variance sigma^2 per sample before the window."""
    n = np.arange(CFG.samples)
    w = np.hanning(CFG.samples)
    x = amplitude * np.exp(2j * np.pi * (40 + delta) * n / CFG.samples)
    if sigma > 0.0:
        x = x + sigma * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape)) / 2**0.5
    return (np.fft.fft(x * w, axis=-1) / w.sum())[..., 37:44]


def test_range_between_bins_is_the_windows_fft_and_its_sd_the_bound():
    """Noise-free, two receivers with their own phases: the offset to 1e-3 bins and the
    amplitude to 0.1%. With noise (400 draws, the bins correlated as the window makes them),
    the offsets' SD is the Cramer-Rao bound to 10% and their mean within 4 standard errors."""
    w = np.hanning(CFG.samples)
    for delta in (-0.5, -0.2, 0.0, 0.3, 0.45):
        amp = _tone_bins(delta, 3.0 * np.exp(1j * np.array([[0.3], [1.9]])))
        est, sd, c, _ = coherent._range_fit(CFG, amp, np.full(2, 1e6))
        assert abs(est - delta) < 1e-3, (delta, est)
        assert np.allclose(np.abs(c), 3.0, rtol=1e-3), (delta, c)
    rng = np.random.default_rng(3)
    sigma = 0.6
    per_bin = sigma**2 * np.sum(w**2) / np.sum(w) ** 2  # a bin's noise variance after the FFT
    est, sds = [], []
    for _ in range(400):
        amp = _tone_bins(0.3, np.ones((2, 1)), rng, sigma)
        e, sd, _, _ = coherent._range_fit(CFG, amp, np.full(2, 1.0 / per_bin))
        est.append(e)
        sds.append(sd)
    est = np.asarray(est)
    bound = float(np.mean(sds))
    assert 0.0 < bound < 0.1
    assert np.std(est) == pytest.approx(bound, rel=0.1)
    assert abs(np.mean(est) - 0.3) < 4.0 * bound / math.sqrt(len(est))


def test_the_range_matched_statistic_is_gamma_on_noise_and_holds_most_of_a_tones_energy():
    """Noise through the Hann window and the FFT (20,000 cells, 4 receivers): each of the
    range-matched filters' statistics has the mean and variance of a Gamma of shape 4 to 3%
    and 8%. A noise-free tone a quarter bin off gives the least-squares energy of its shape
    in the 7 bins whitened by their correlation (an independent computation), over 1.3 times
    its own bin's and under the unwindowed transform's ``rx N |A|^2 / sigma^2``: most of the
    window's loss is recovered."""
    rng = np.random.default_rng(11)
    w = np.hanning(CFG.samples)
    per_bin = np.sum(w**2) / np.sum(w) ** 2  # a bin's noise variance for unit noise a sample
    x = rng.standard_normal((20000, 4, CFG.samples)) + 1j * rng.standard_normal(
        (20000, 4, CFG.samples)
    )
    y = np.fft.fft(x / 2**0.5 * w, axis=-1) / w.sum() / math.sqrt(per_bin)
    taps = coherent._filters(CFG.samples)
    for i in range(len(taps)):
        t = coherent._matched(y, taps[i : i + 1], 40, 41)[:, 0]
        assert np.mean(t) == pytest.approx(4.0, rel=0.03), i
        assert np.var(t) == pytest.approx(4.0, rel=0.08), i
    n = np.arange(CFG.samples)
    tone = 0.1 * np.exp(2j * np.pi * 40.25 * n / CFG.samples)
    spec = np.fft.fft(tone * w) / w.sum() / math.sqrt(per_bin)
    t = float(coherent._matched(np.broadcast_to(spec, (1, 4, CFG.samples)), taps, 40, 41)[0, 0])
    # the same by least squares in the bins whitened by their correlation's Cholesky factor
    # (computed here from the window), the tone's shape from the FFT of a tone a quarter off
    k = np.arange(-3, 4)
    cov = np.exp(-2j * np.pi * (k[:, None] - k[None, :])[..., None] * n / CFG.samples) @ w**2
    chol = np.linalg.cholesky(cov / np.sum(w**2))
    shape = np.fft.fft(np.exp(2j * np.pi * 40.25 * n / CFG.samples) * w)[37:44]
    a = np.linalg.solve(chol, shape)[:, None]
    b = np.linalg.solve(chol, spec[37:44])
    fit = np.linalg.lstsq(a, b, rcond=None)[0]
    assert t == pytest.approx(4 * float(np.sum(np.abs(a @ fit) ** 2)), rel=1e-6)
    full = 4 * CFG.samples * 0.1**2  # the unwindowed transform's energy
    single = 4 * abs(spec[40]) ** 2  # the tone's bin alone (a quarter bin off its centre)
    assert 1.3 * single < t < full, (single, t, full)


def test_a_point_the_map_cannot_detect_is_found_beside_a_known_strong_one():
    """A -27 dBsm point at 8 m (the magnitude map's deflection under 25: the fit's keep rule
    drops it) beside a 0 dBsm one at 12 m given as known, in clutter with the empty site's
    sweep subtracted, 3 seeds: one new object each time, at the weak point; its range and
    azimuth within 4 Cramer-Rao SDs of the measurable truth, (error / SD)^2 averaging under
    chi-square's 99.9% point for 6 degrees of freedom over 6 (3.7), its RCS within 2 dB."""
    weak, strong = PointTarget(8.0, 75.0, rcs_dbsm=-27.0), PointTarget(12.0, 100.0, rcs_dbsm=0.0)
    scat = scene_scatterers([weak])
    assert float(crb.deflection(RADAR, [scat], background=True)[0]) < 25.0
    r0, a0 = (float(v[0]) for v in echoes.measurable(CFG, RADAR.beam, scat))
    known = pd.DataFrame({"range_m": [12.0], "angle_deg": [100.0]})
    z2 = []
    for seed in range(3):
        key = jax.random.key(seed)
        ds = sweep_map([weak, strong], key)
        bg = sweep_map([weak, strong], key, empty=True)
        found = coherent.detect_coherent(ds, radar=RADAR, background=bg, known=known)
        assert len(found) == 1, (seed, found.to_string())
        row = found.iloc[0]
        dr, da = row.range_m - r0, row.angle_deg - a0
        assert abs(dr) < 4.0 * row.range_sd and abs(da) < 4.0 * row.angle_sd, (seed, row, r0, a0)
        assert abs(row.rcs_dbsm + 27.0) < 2.0 and row.focus_ok, (seed, row)
        assert row.statistic > found.attrs["threshold"] and not found.attrs["exhausted"]
        z2 += [(dr / row.range_sd) ** 2, (da / row.angle_sd) ** 2]
        if seed == 0:
            # the frames 70-80 deg lost whole, in the map and its background: left out of the
            # statistic, the floor and CLEAN, the point is still one object of the same RCS
            used = np.where(np.abs(ds["frame_deg"].values - 75.0) <= 5.0, 0, CFG.chirps)
            assert (used == 0).sum() == 44
            gone = [m.assign(chirps_used=("angle", used)) for m in (ds, bg)]
            lost = coherent.detect_coherent(gone[0], radar=RADAR, background=gone[1], known=known)
            assert len(lost) == 1 and lost.components[0] == 1, lost.to_string()
            assert abs(lost.rcs_dbsm[0] - row.rcs_dbsm) < 1.0, (lost, row)
            assert abs(lost.range_m[0] - r0) < 4.0 * lost.range_sd[0]
    assert np.mean(z2) < 3.7, z2


def test_a_cars_faces_are_grouped_with_its_known_detection():
    """A car at 12 m seen obliquely, its empty site subtracted: CLEAN finds several of its
    faces, and all of them join the known detection at its measurable position within the
    default 3 m, so nothing new is reported; at 1 m some stand alone."""
    car = Car(12.0, 90.0, heading_deg=120.0)
    r0, a0 = (float(v[0]) for v in echoes.measurable(CFG, RADAR.beam, scene_scatterers([car])))
    key = jax.random.key(2)
    ds, bg = sweep_map([car], key), sweep_map([car], key, empty=True)
    known = pd.DataFrame({"range_m": [r0], "angle_deg": [a0]})
    found = coherent.detect_coherent(ds, radar=RADAR, background=bg, known=known)
    assert len(found) == 0 and found.attrs["components"] >= 3, (found.attrs, found.to_string())
    near = coherent.detect_coherent(ds, radar=RADAR, background=bg, known=known, merge_m=1.0)
    assert len(near) >= 1


def test_noise_alone_gives_nothing_and_the_refusals():
    """The empty site twice (the same clutter, fresh noise), one less the other: no object at
    the default false alarm probability of 0.01 a map; bad options are refused by name."""
    key = jax.random.key(5)
    site = [PointTarget(9.0, 90.0)]
    ds, bg = sweep_map(site, key, empty=True), sweep_map(site, key, empty=True, noise_tag=8)
    found = coherent.detect_coherent(ds, radar=RADAR, background=bg)
    assert len(found) == 0 and found.attrs["components"] == 0, found.to_string()
    # frames whose every chirp a capture lost hold no measurement: zero, and still nothing
    used = np.where(np.arange(ds.sizes["angle"]) % 50 == 7, 0, CFG.chirps)
    lost = ds.assign(chirps_used=("angle", used))
    z = aperture.moving(lost, bg)
    assert not z[:, used == 0].any() and z[:, used > 0].all()
    assert len(coherent.detect_coherent(lost, radar=RADAR, background=bg)) == 0
    bad: list[tuple[dict[str, Any], str]] = [
        ({"pfa": 0.0}, "pfa is 0.0"),
        ({"pfa": 1.5}, "pfa is 1.5"),
        ({"merge_m": -1.0}, "merge_m is -1.0"),
        ({"max_components": 0}, "max_components is 0"),
        ({"min_range_m": 80.0}, "min_range_m is 80.0"),
        ({"known": pd.DataFrame({"range_m": [1.0]})}, "known has no column 'angle_deg'"),
        ({"min_range_m": math.nan}, "min_range_m is nan, expected a positive number"),
        ({"pfa": True}, "pfa is True"),
    ]
    for kw, msg in bad:
        with pytest.raises(ValueError, match=msg):
            coherent.detect_coherent(ds, radar=RADAR, background=bg, **kw)
    assert len(coherent.detect_coherent(ds, radar=RADAR, background=bg, pfa=np.float32(0.01))) == 0
    broken = ds.copy(deep=True)
    broken["profile"].values[1, 20, 60, 0] = np.nan
    with pytest.raises(
        ValueError, match="1 non-finite values .the first at rx 1, frame 20, bin 60"
    ):
        coherent.detect_coherent(broken, radar=RADAR, background=bg)
    with pytest.raises(ValueError, match="no complex range profiles"):
        coherent.detect_coherent(ds.drop_vars(["profile"]), radar=RADAR)


def test_the_docstring_examples_run():
    result = doctest.testmod(coherent)
    assert result.attempted >= 3 and result.failed == 0
