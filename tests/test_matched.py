"""The matched-filter detector: its statistic against a direct sum, its null distribution on
the model's own noise, its SNR against the model's chi-square, and what CFAR cannot see."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from estimators import matched
from estimators.cfar import detect_cfar
from rotsim import config as cfgmod
from rotsim import expected
from rotsim.config import RadarConfig
from rotsim.expected import MapTargets
from rotsim.mapsim import sample_map
from rotsim.signal import Radar

CFG = RadarConfig(frames=240, fov_deg=120.0, chirps=16)
RADAR = Radar(config=CFG)
PHYS_R, PHYS_A = expected.physical_axes(CFG, "reference")
DR = float(cfgmod.range_bin(CFG))


def _on(range_bin: int, quarter: int, angle_frame: int) -> tuple[float, float]:
    """A physical position on bin ``range_bin`` plus ``quarter`` / 4 of a bin."""
    return float(PHYS_R[range_bin]) + quarter / 4 * DR, float(PHYS_A[angle_frame])


def _deflection(targets: MapTargets) -> float:
    """sqrt(chi-square) of the targets against the empty map: the ideal detector's SNR."""
    with_t = expected.expected_map(RADAR, targets)
    none = expected.expected_map(RADAR, MapTargets(range_m=10.0, angle_deg=0.0, rcs_dbsm=-300.0))
    var = np.asarray(none.variance) / CFG.rx
    live = var > 0
    d = np.asarray(with_t.mean) - np.asarray(none.mean)
    return float(np.sqrt(np.sum(d[live] ** 2 / var[live])))


def test_statistic_is_the_direct_weighted_sum():
    ds = sample_map(RADAR, MapTargets(*_on(60, 1, 120), rcs_dbsm=-5.0), jax.random.key(1))
    h = matched.template(RADAR, "reference", offsets=4)
    r, valid = matched._residual(ds, None)
    sd = matched.MAD_SD * np.array(
        [
            np.median(np.abs(c[v] - np.median(c[v]))) if v.any() else np.nan
            for c, v in zip(r.T, valid.T, strict=True)
        ]
    )
    live = valid & np.isfinite(sd) & (sd > 0)
    w = np.where(live, 1.0 / np.where(live, sd, 1.0) ** 2, 0.0)
    stat = matched.matched_statistic(ds, radar=RADAR, offsets=4)
    scale = np.asarray(stat.attrs["z_scale"])
    ha, hb = h.shape[1] // 2, h.shape[2] // 2
    for f, b in [(120, 60), (3, 40), (236, 100), (50, 26)]:  # middle, both edges, first live bin
        direct = []
        for hk in h:
            num = den = removed = 0.0  # removed: the variance the bins' means take out
            for j in range(-hb, hb + 1):
                if not 0 <= b + j < r.shape[1]:
                    continue
                col = 0.0
                for i in range(-ha, ha + 1):
                    if 0 <= f + i < r.shape[0]:
                        num += hk[i + ha, j + hb] * w[f + i, b + j] * r[f + i, b + j]
                        den += hk[i + ha, j + hb] ** 2 * w[f + i, b + j]
                        col += hk[i + ha, j + hb] * live[f + i, b + j]
                n = live[:, b + j].sum()
                removed += w[:, b + j].max() * col**2 / n if n else 0.0
            direct.append(num / np.sqrt(den - removed))
        direct = np.array(direct) / scale
        assert float(stat["z"].values[f, b]) == pytest.approx(direct.max(), rel=1e-6, abs=1e-9)
        assert float(stat["offset_bins"].values[f, b]) == np.argmax(direct) / 4


def test_null_statistic_is_standard_normal_on_the_models_noise():
    """With an empty-site map of independent noise each offset's z is N(0, 1): its robust SD
    (z_scale) is 1, and the unscaled z of 20 pixels far apart on each of 12 seeded maps
    passes a Kolmogorov-Smirnov test against the standard normal at 1%."""
    from scipy import stats

    empty = MapTargets(range_m=10.0, angle_deg=0.0, rcs_dbsm=-300.0)
    pixels = [(f, b) for f in (40, 120, 200) for b in range(30, 131, 16)][:20]
    scales, draws = [], []
    for seed in range(12):
        ds = sample_map(RADAR, empty, jax.random.key(100 + seed))
        bg = sample_map(RADAR, empty, jax.random.key(300 + seed))
        stat = matched.matched_statistic(ds, background=bg, radar=RADAR, offsets=1)
        scales.append(stat.attrs["z_scale"][0])
        raw = stat["z"].values * scales[-1]
        draws += [raw[f, b] for f, b in pixels]
    assert abs(np.mean(scales) - 1.0) < 0.05, scales
    assert stats.kstest(draws, "norm").pvalue > 0.01


def test_weak_target_z_is_its_deflection_and_cfar_misses_it():
    """A target whose brightest pixel is under one noise SD. The matched filter's z is the
    model's sqrt(chi-square) D, less what the floor's estimate costs: D / sqrt(2) with an
    empty-site map of its own noise, D sqrt(1 - c) with each bin's mean removed (``c``: the
    template's share in its bins' means, 0.4 on this 240-frame map). Means of 6 seeds within
    3 standard errors and 10% (the linearisation). At the default threshold the matched
    filter finds it on all 6 maps, CFAR at 1e-4 on at most half (measured: 2)."""
    (r0, a0) = _on(70, 2, 100)
    t = MapTargets(r0, a0, rcs_dbsm=-4.0)
    ideal = _deflection(t)
    mean = expected.expected_map(RADAR, t)
    none = expected.expected_map(RADAR, MapTargets(range_m=10.0, angle_deg=0.0, rcs_dbsm=-300.0))
    var = np.asarray(none.variance) / CFG.rx
    live = var > 0
    peak_snr = float(np.max(np.asarray(mean.mean - none.mean)[live] / np.sqrt(var[live])))
    assert 5.0 < ideal < 12.0 and peak_snr < 1.0, (ideal, peak_snr)
    h = matched.template(RADAR, "reference", offsets=4)[2]
    c = float(np.sum(h.sum(axis=0) ** 2) / (CFG.frames * np.sum(h**2)))
    zs: dict[str, list[float]] = {"background": [], "mean": []}
    cfar_near = 0
    for seed in range(6):
        ds = sample_map(RADAR, t, jax.random.key(200 + seed))
        bg = sample_map(RADAR, MapTargets(r0, a0, rcs_dbsm=-300.0), jax.random.key(400 + seed))
        for how, empty in (("background", bg), ("mean", None)):
            det = matched.detect_matched(ds, background=empty, radar=RADAR, z=3.0)
            phys = expected.labels_to_physical(ds, det[["range_m", "angle_deg"]].to_numpy())
            near = (np.abs(phys[:, 0] - r0) < 2 * DR) & (np.abs(phys[:, 1] - a0) < 12.0)
            assert near.sum() == 1, (how, det)
            zs[how].append(float(det.z[near].iloc[0]))
        cd = detect_cfar(ds)
        if len(cd):
            cp = expected.labels_to_physical(ds, cd[["range_m", "angle_deg"]].to_numpy())
            cfar_near += int(np.any((np.abs(cp[:, 0] - r0) < 0.5) & (np.abs(cp[:, 1] - a0) < 10.0)))
    for how, want in (("background", ideal / np.sqrt(2.0)), ("mean", ideal * np.sqrt(1.0 - c))):
        assert abs(np.mean(zs[how]) - want) < 3.0 / np.sqrt(6) + 0.1 * want, (how, zs[how], want)
    assert min(zs["mean"]) >= 4.0, zs
    assert cfar_near <= 3


def test_edge_target_is_seen_through_half_its_beam():
    (r0, a0) = _on(60, 0, 0)
    t = MapTargets(r0, a0, rcs_dbsm=-3.0)
    ds = sample_map(RADAR, t, jax.random.key(3))
    bg = sample_map(RADAR, MapTargets(r0, a0, rcs_dbsm=-300.0), jax.random.key(13))
    det = matched.detect_matched(ds, background=bg, radar=RADAR, z=5.0)
    phys = expected.labels_to_physical(ds, det[["range_m", "angle_deg"]].to_numpy())
    assert len(det) == 1
    assert abs(phys[0, 0] - r0) < DR
    assert abs(phys[0, 1] - a0) < 3.0
    assert det.z.iloc[0] == pytest.approx(_deflection(t) / np.sqrt(2.0), rel=0.25)


def test_bright_target_gives_one_detection_not_its_side_lobes():
    t = MapTargets(*_on(60, 2, 120), rcs_dbsm=20.0)
    ds = sample_map(RADAR, t, jax.random.key(4))
    det = matched.detect_matched(ds, radar=RADAR, z=5.0)
    assert det.z.iloc[0] > 20  # the Rice mean grows as the amplitude here, not the power
    assert len(det) == 1, det


def test_background_is_subtracted_and_checked():
    """A static return in both maps is not detected; a target beside it is."""
    (rs, as_), (rt, at) = _on(50, 0, 80), _on(80, 1, 160)
    static = MapTargets(rs, as_, rcs_dbsm=0.0)
    both = MapTargets(
        range_m=np.array([rs, rt]), angle_deg=np.array([as_, at]), rcs_dbsm=np.array([0.0, 0.0])
    )
    ds = sample_map(RADAR, both, jax.random.key(5))
    bg = sample_map(RADAR, static, jax.random.key(6))
    det = matched.detect_matched(ds, background=bg, radar=RADAR, z=5.0)
    phys = expected.labels_to_physical(ds, det[["range_m", "angle_deg"]].to_numpy())
    assert len(det) == 1 and abs(phys[0, 1] - at) < 3.0 and abs(phys[0, 0] - rt) < DR, det
    other = sample_map(
        Radar(config=RadarConfig(frames=120, fov_deg=120.0, chirps=16)), static, jax.random.key(6)
    )
    with pytest.raises(ValueError, match="angle_deg axis"):
        matched.detect_matched(ds, background=other, radar=RADAR)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"z": -1.0}, "z is -1.0, expected a positive"),
        ({"z": float("nan")}, "z is nan"),
        ({"offsets": 0}, "offsets is 0, expected an integer >= 1"),
        ({"separation_deg": -2.0}, "separation_deg is -2.0"),
    ],
)
def test_bad_input_is_named(kwargs, match):
    ds = sample_map(RADAR, MapTargets(*_on(60, 0, 120), rcs_dbsm=0.0), jax.random.key(7))
    with pytest.raises(ValueError, match=match):
        matched.detect_matched(ds, radar=RADAR, **kwargs)
