"""CFAR baseline (estimators/cfar.py): false-alarm rate, detection, grouping, conversions."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from estimators.cfar import (
    COLUMNS,
    alpha_ca,
    alpha_os,
    background_subtract,
    cfar_2d,
    detect_cfar,
    equivalent_looks,
    group_detections,
    to_power,
)
from rotsim.dataset import make_map

D_ANG, D_RNG = 0.5, 0.2  # test grid: 0.5 deg rows, 0.2 m bins


def power_map(power: np.ndarray, *, d_ang: float = D_ANG, d_rng: float = D_RNG, angle0=0.0):
    """A one-receiver power map (linear) on a regular grid."""
    p = np.asarray(power, dtype=np.float64)
    ang = angle0 + np.arange(p.shape[0]) * d_ang
    rng = 1.0 + np.arange(p.shape[1]) * d_rng
    return make_map(p[None], ang, rng, mode="calibrated", quantity="power", db=False)


def complex_noise(rng: np.random.Generator, shape) -> np.ndarray:
    """Unit-power circular complex Gaussian noise."""
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / math.sqrt(2.0)


# ---------------------------------------------------------------- scale factors


def test_alpha_ca_gives_pfa_for_exponential_power():
    for n in (1, 8, 112, 1000):
        a = float(alpha_ca(n, 1e-4))
        assert (1.0 + a / n) ** (-n) == pytest.approx(1e-4, rel=1e-10)
    assert float(alpha_ca(1, 0.1)) == pytest.approx(9.0, rel=1e-12)
    assert np.isinf(alpha_ca(0, 0.1))


def test_alpha_os_solves_the_exact_product():
    for n, k in [(24, 18), (112, 84), (640, 480)]:
        a = alpha_os(n, k, 1e-4)
        prod = np.prod([(n - i) / (n - i + a) for i in range(k)])
        assert prod == pytest.approx(1e-4, rel=1e-9)


def test_gamma_looks_reduce_to_exponential_at_one_look():
    # the Beta quantile (CA) and the quadrature (OS) paths, at looks just above 1
    assert float(alpha_ca(112, 1e-4, looks=1.0 + 1e-9)) == pytest.approx(
        float(alpha_ca(112, 1e-4)), rel=1e-6
    )
    assert alpha_os(112, 84, 1e-4, looks=1.0 + 1e-9) == pytest.approx(
        alpha_os(112, 84, 1e-4), rel=1e-3
    )


# ---------------------------------------------------------------- false-alarm rate


@pytest.mark.parametrize("method", ["ca", "os"])
@pytest.mark.parametrize("looks", [1, 4])
def test_false_alarm_rate_within_factor_two(method, looks):
    # 160 000 cells at pfa 1e-3: 160 expected false alarms, Poisson spread about 8 %
    rng = np.random.default_rng(12345 + looks)
    power = rng.gamma(looks, 1.0 / looks, size=(400, 400))  # mean of `looks` exponentials
    mask, thr = cfar_2d(
        power, method=method, guard=(1, 1), train=(4, 4), pfa=1e-3, looks=float(looks)
    )
    rate = mask.mean()
    assert 0.5e-3 < rate < 2e-3, rate
    assert np.all(np.isfinite(thr))


def test_ca_edges_use_only_existing_cells_and_skip_nan():
    rng = np.random.default_rng(3)
    power = rng.exponential(size=(30, 25))
    power[10, 10] = np.nan
    guard, train, pfa = (1, 2), (3, 2), 1e-3
    mask, thr = cfar_2d(power, guard=guard, train=train, pfa=pfa)
    for i, j in [(0, 0), (29, 24), (0, 12), (15, 0), (11, 11), (15, 12)]:
        cells = [
            power[a, b]
            for a in range(i - 4, i + 5)
            for b in range(j - 4, j + 5)
            if 0 <= a < 30
            and 0 <= b < 25
            and (abs(a - i) > guard[0] or abs(b - j) > guard[1])
            and np.isfinite(power[a, b])
        ]
        n = len(cells)
        assert thr[i, j] == pytest.approx(float(alpha_ca(n, pfa)) * np.mean(cells), rel=1e-9)
    assert not mask[10, 10]


def test_os_threshold_is_scaled_order_statistic():
    rng = np.random.default_rng(4)
    power = rng.exponential(size=(40, 40))
    guard, train, pfa, rank = (1, 1), (3, 2), 1e-3, 0.75
    _, thr = cfar_2d(power, method="os", guard=guard, train=train, pfa=pfa, os_rank=rank)
    i, j = 20, 17
    cells = sorted(
        power[a, b]
        for a in range(i - 4, i + 5)
        for b in range(j - 3, j + 4)
        if abs(a - i) > 1 or abs(b - j) > 1
    )
    n = len(cells)  # 9 x 7 - 3 x 3 = 54
    k = math.floor(rank * n + 0.5)
    assert n == 54 and k == 41
    assert thr[i, j] == pytest.approx(alpha_os(n, k, pfa) * cells[k - 1], rel=1e-12)


# ---------------------------------------------------------------- detection and grouping


@pytest.mark.parametrize("method", ["ca", "os"])
def test_point_target_of_20_db_detected_at_its_cell(method):
    rng = np.random.default_rng(7)
    field = complex_noise(rng, (200, 100))
    field[120, 40] += 10.0  # amplitude 10 over unit-power noise: SNR 20 dB
    ds = power_map(np.abs(field) ** 2)
    df = detect_cfar(ds, method=method, pfa=1e-4)
    r0, a0 = float(ds.range_m[40]), float(ds.angle_deg[120])
    hit = df[(df["peak_range_m"] == r0) & (df["peak_angle_deg"] == a0)]
    assert len(hit) == 1
    assert float(hit["range_m"].iloc[0]) == pytest.approx(r0, abs=D_RNG / 2)
    assert float(hit["angle_deg"].iloc[0]) == pytest.approx(a0, abs=D_ANG / 2)


def two_blobs(rng, angles, *, shape=(240, 80), col=40, peak=1000.0):
    p = rng.exponential(size=shape)
    ang = np.arange(shape[0]) * D_ANG
    for a0 in angles:
        p[:, col] += peak * np.exp(-0.5 * ((ang - a0) / 0.5) ** 2)  # sigma 0.5 deg
    return power_map(p)


@pytest.mark.parametrize("method", ["ca", "os"])
def test_two_targets_10_deg_apart_give_two_groups(method):
    ds = two_blobs(np.random.default_rng(8), [55.0, 65.0])
    df = detect_cfar(ds, method=method, pfa=1e-6)
    assert len(df) == 2
    assert sorted(df["angle_deg"].round(1)) == [55.0, 65.0]
    assert np.allclose(df["range_m"], float(ds.range_m[40]))
    merged = detect_cfar(ds, method=method, pfa=1e-6, merge_deg=12.0)
    assert len(merged) == 1


def test_group_centroid_is_power_weighted():
    mask = np.zeros((4, 5), dtype=bool)
    power = np.zeros((4, 5))
    ang = np.array([0.0, 10.0, 20.0, 30.0])
    rng = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    mask[1, 1], power[1, 1] = True, 1.0  # (0.5 m, 10 deg)
    mask[1, 2], power[1, 2] = True, 3.0  # (1.0 m, 10 deg)
    mask[2, 2], power[2, 2] = True, 4.0  # (1.0 m, 20 deg)
    power[0, 0] = 100.0  # not detected: no weight
    df = group_detections(mask, power, (ang, rng))
    # range: (1*0.5 + 3*1.0 + 4*1.0) / 8 = 7.5 / 8; angle: (1*10 + 3*10 + 4*20) / 8 = 120 / 8
    assert len(df) == 1
    row = df.iloc[0]
    assert row["range_m"] == pytest.approx(0.9375)
    assert row["angle_deg"] == pytest.approx(15.0)
    assert row["peak_power"] == 4.0 and row["cells"] == 3
    assert (row["peak_range_m"], row["peak_angle_deg"]) == (1.0, 20.0)


def test_group_merge_gap_and_min_cells():
    ang, rng = np.arange(10) * 1.0, np.arange(30) * 0.1
    mask = np.zeros((10, 30), dtype=bool)
    power = np.ones((10, 30))
    mask[5, 10] = mask[5, 15] = True  # 0.5 m apart: merged at merge_m=0.5
    mask[5, 26] = True  # 1.1 m from the others: its own group
    df = group_detections(mask, power, (ang, rng), merge_m=0.5, merge_deg=0.0)
    assert sorted(df["cells"].tolist()) == [1, 2]
    df = group_detections(mask, power, (ang, rng), merge_m=0.4, merge_deg=0.0)
    assert len(df) == 3
    df = group_detections(mask, power, (ang, rng), merge_m=0.5, min_cells=2)
    assert df["cells"].tolist() == [2]
    # the angle gap must be small too: 0.5 m apart in range but 3 rows (3 deg) apart in angle
    mask2 = np.zeros((10, 30), dtype=bool)
    mask2[2, 10] = mask2[5, 15] = True
    assert len(group_detections(mask2, power, (ang, rng), merge_m=0.5, merge_deg=2.0)) == 2
    assert len(group_detections(mask2, power, (ang, rng), merge_m=0.5, merge_deg=3.0)) == 1


def test_circular_angle_joins_groups_across_the_seam():
    p = np.random.default_rng(9).exponential(size=(360, 60))
    ang = np.arange(360) * 1.0  # 0..359 deg, a full scan
    for a in (358, 359, 0, 1):
        p[a, 30] += 2000.0
    ds = make_map(p[None], ang, 1 + 0.2 * np.arange(60), mode="scan", quantity="power", db=False)
    flat = detect_cfar(ds, pfa=1e-7, merge_deg=0.0)
    circ = detect_cfar(ds, pfa=1e-7, merge_deg=0.0, circular_angle=True)
    assert len(flat) == 2
    assert len(circ) == 1
    a = float(circ["angle_deg"].iloc[0])
    assert min(a, 360.0 - a) == pytest.approx(0.5, abs=0.05)


# ---------------------------------------------------------------- background


def test_background_subtract_values():
    p = np.array([[5.0, 1.0, np.nan]])
    c = np.array([[2.0, 3.0, 1.0]])
    np.testing.assert_array_equal(background_subtract(p, c), [[3.0, 0.0, np.nan]])
    c0 = np.array([[2.0, 0.0, 1.0]])
    np.testing.assert_array_equal(background_subtract(p, c0, mode="ratio"), [[2.5, np.nan, np.nan]])
    with pytest.raises(ValueError, match="clutter_power has shape"):
        background_subtract(p, np.ones((2, 3)))
    with pytest.raises(ValueError, match="mode must be one of"):
        background_subtract(p, c, mode="divide")


@pytest.mark.parametrize("mode", ["subtract", "ratio"])
def test_background_removes_static_clutter_blob(mode):
    rng = np.random.default_rng(10)
    shape = (200, 80)
    blob = np.zeros(shape)
    blob[60:66, 20:24] = 1000.0  # a static reflector, 6 rows x 4 bins
    scene = rng.exponential(size=shape) + blob
    scene[150, 60] += 1000.0  # a target, absent from the clutter sweep
    clutter = rng.gamma(16.0, 1.0 / 16.0, size=shape) + blob  # 16 target-free sweeps averaged
    ds, bg = power_map(scene), power_map(clutter)
    ang, rng_m = ds["angle_deg"].values, ds["range_m"].values

    def at_blob(df: pd.DataFrame) -> pd.DataFrame:  # peak within a cell of the blob
        near_a = df["peak_angle_deg"].between(ang[59], ang[66])
        near_r = df["peak_range_m"].between(rng_m[19], rng_m[24])
        return df.loc[near_a & near_r]

    plain = detect_cfar(ds, pfa=1e-6)
    assert len(at_blob(plain)) == 1
    for background in (bg, clutter):  # a map or plain power
        clean = detect_cfar(ds, pfa=1e-6, background=background, background_mode=mode)
        assert len(at_blob(clean)) == 0
        hit = (clean["peak_angle_deg"] == ang[150]) & (clean["peak_range_m"] == rng_m[60])
        assert int(hit.sum()) == 1


# ---------------------------------------------------------------- conversions


def one_rx_map(values, quantity, db):
    v = np.asarray(values, dtype=np.float64)
    return make_map(
        v[None],
        np.arange(v.shape[0]) * 1.0,
        np.arange(v.shape[1]) * 1.0,
        mode="figure",
        quantity=quantity,
        db=db,
    )


def test_to_power_conversions_are_exact():
    v = np.array([[0.5, 2.0, 0.0], [3.0, 0.25, 1.0]])
    np.testing.assert_array_equal(to_power(one_rx_map(v, "power", False), 0), v)
    np.testing.assert_array_equal(to_power(one_rx_map(v, "magnitude", False), 0), v**2)
    np.testing.assert_array_equal(to_power(one_rx_map(v, "normalised magnitude", False), 0), v**2)
    x = np.array([[-10.0, 0.0, 20.0], [-np.inf, 30.0, np.nan]])
    p_db = to_power(one_rx_map(x, "power", True), 0)
    np.testing.assert_allclose(p_db, [[0.1, 1.0, 100.0], [0.0, 1000.0, np.nan]], rtol=1e-14)
    m_db = to_power(one_rx_map(x, "magnitude", True), 0)  # 20 dB of magnitude = 100 in power
    np.testing.assert_allclose(m_db, [[0.1, 1.0, 100.0], [0.0, 1000.0, np.nan]], rtol=1e-14)
    assert m_db[1, 0] == 0.0


def test_to_power_receivers():
    rng = np.random.default_rng(11)
    mag = rng.random((3, 4, 5))
    ds = make_map(
        mag, np.arange(4.0), np.arange(5.0), mode="magnitude", quantity="magnitude", db=False
    )
    np.testing.assert_allclose(to_power(ds), (mag**2).mean(axis=0), rtol=1e-15)  # non-coherent
    np.testing.assert_array_equal(to_power(ds, 2), mag[2] ** 2)
    generic = make_map(
        mag, np.arange(4.0), np.arange(5.0), mode="figure", quantity="intensity", db=False
    )
    with pytest.raises(ValueError, match="quantity is 'intensity'"):
        to_power(generic, 0)
    np.testing.assert_array_equal(to_power(generic, 0, quantity="power"), mag[0])


def test_equivalent_looks():
    rng = np.random.default_rng(12)
    assert equivalent_looks(rng.exponential(size=(4000, 20))) == pytest.approx(1.0, abs=0.1)
    assert equivalent_looks(rng.gamma(9.0, size=(4000, 20))) == pytest.approx(9.0, rel=0.1)
    ds = power_map(rng.gamma(9.0, size=(300, 40)))
    assert detect_cfar(ds, looks="auto").attrs["looks"] == pytest.approx(9.0, rel=0.2)


# ---------------------------------------------------------------- errors and empty maps


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"power": np.ones(10)}, "2-D array"),
        ({"power": -np.ones((5, 5))}, "linear power >= 0"),
        ({"power": np.full((5, 5), "a")}, "real numeric"),
        ({"method": "go"}, "method must be one of"),
        ({"guard": (-1, 2)}, "guard must be a pair"),
        ({"guard": (1.5, 2)}, "guard must be a pair"),
        ({"train": (3,)}, "train must be a pair"),
        ({"train": (0, 0)}, "at least one non-zero"),
        ({"pfa": 0.0}, "pfa must be a probability"),
        ({"pfa": 1.5}, "pfa must be a probability"),
        ({"os_rank": 0.0}, "os_rank must be"),
        ({"looks": 0.5}, "looks must be"),
        ({"valid": np.ones((4, 4), bool)}, "valid must be a boolean array of shape"),
        ({"circular_angle": True, "train": (9, 1)}, "circular angle axis"),
    ],
)
def test_cfar_2d_bad_inputs(kwargs, match):
    args = {"power": np.ones((12, 12)), **kwargs}
    power = args.pop("power")
    with pytest.raises((ValueError, TypeError), match=match):
        cfar_2d(power, **args)


def test_map_level_bad_inputs():
    ds = power_map(np.ones((20, 20)))
    with pytest.raises(TypeError, match="xarray.Dataset"):
        detect_cfar(np.ones((20, 20)))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rx must be 'mean' or an integer in"):
        to_power(ds, 3)
    with pytest.raises(ValueError, match="rx must be a receiver index or 'mean'"):
        to_power(ds, "max")
    with pytest.raises(ValueError, match="rx must be"):
        to_power(ds, True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="background has shape"):
        detect_cfar(ds, background=np.ones((20, 19)))
    with pytest.raises(ValueError, match="guard_m must be a finite number >= 0"):
        detect_cfar(ds, guard_m=-1.0)
    with pytest.raises(ValueError, match="looks must be a number >= 1 or 'auto'"):
        detect_cfar(ds, looks="many")
    with pytest.raises(ValueError, match="negative values"):
        to_power(one_rx_map(-np.ones((2, 2)), "magnitude", False), 0)
    with pytest.raises(ValueError, match="mask must be a 2-D boolean"):
        group_detections(np.ones((3, 3)), np.ones((3, 3)), (np.arange(3.0), np.arange(3.0)))
    with pytest.raises(ValueError, match="axes have lengths"):
        group_detections(np.ones((3, 3), bool), np.ones((3, 3)), (np.arange(3.0), np.arange(4.0)))


def assert_empty_table(df: pd.DataFrame) -> None:
    assert isinstance(df, pd.DataFrame) and len(df) == 0
    assert set(COLUMNS) <= set(df.columns)


def test_empty_maps_give_empty_tables():
    assert_empty_table(detect_cfar(power_map(np.zeros((50, 40)))))
    assert_empty_table(detect_cfar(power_map(np.zeros((0, 40)))))
    quiet = np.random.default_rng(13).exponential(size=(50, 40))
    assert_empty_table(detect_cfar(power_map(quiet), pfa=1e-12))
    assert_empty_table(detect_cfar(power_map(quiet), method="os", pfa=1e-12))
    none = np.zeros((5, 5), dtype=bool)
    assert_empty_table(group_detections(none, np.ones((5, 5)), (np.arange(5.0), np.arange(5.0))))


def test_blanked_range_bins_are_not_data():
    # the reference processing zeroes the first range bins: the detector must treat them as
    # missing, i.e. behave as on the map without them
    rng = np.random.default_rng(14)
    p = rng.exponential(size=(200, 60))
    p[100, 14] += 1000.0
    blanked = p.copy()
    blanked[:, :10] = 0.0
    for method in ("ca", "os"):
        full = detect_cfar(power_map(blanked), method=method, pfa=1e-5)
        crop = make_map(
            p[None, :, 10:],
            np.arange(200) * D_ANG,
            1.0 + np.arange(10, 60) * D_RNG,
            mode="calibrated",
            quantity="power",
            db=False,
        )
        pd.testing.assert_frame_equal(full, detect_cfar(crop, method=method, pfa=1e-5))
        assert len(full) >= 1
