"""The paper's morphological estimator (estimators.morph): each step on hand-made images with known
answers, the whole chain on synthetic MATLAB-like renders and numeric maps, and the real map."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from estimators import morph
from rotsim.dataset import make_map
from rotsim.io.figure import find_plot_box, read_image
from rotsim.render import render_figure

PARULA_LOW = (0.2422, 0.1504, 0.6603)
PARULA_HIGH = (0.9769, 0.9839, 0.0805)

# synthetic scene: 800 angles x 138 ranges, -30 dB floor, three +15 dB blobs
N_ANG, N_RNG = 800, 138
DA, DR = 180.0 / N_ANG, 27.0 / N_RNG
ANG = (np.arange(N_ANG) + 0.5) * DA
RNG = (np.arange(N_RNG) + 0.5) * DR
BLOBS = [(6.0, 40.0), (12.5, 95.0), (20.0, 140.0)]  # (range m, angle deg)
RANGE_EXTENT = (RNG[0] - DR / 2, RNG[-1] + DR / 2)
ANGLE_EXTENT = (ANG[0] - DA / 2, ANG[-1] + DA / 2)


def synthetic_map(n_rx: int = 4, seed: int = 0, blobs=BLOBS, widths=None):
    rng = np.random.default_rng(seed)
    a, r = np.meshgrid(ANG, RNG, indexing="ij")
    out = []
    for _ in range(n_rx):
        db = -30.0 + rng.normal(0.0, 0.7, a.shape)
        for i, (r0, a0) in enumerate(blobs):
            sr, sa = (0.35, 8.0) if widths is None else widths[i]
            db += 15.0 * np.exp(-0.5 * ((r - r0) / sr) ** 2 - 0.5 * ((a - a0) / sa) ** 2)
        out.append(db)
    return make_map(np.stack(out), ANG, RNG, mode="magnitude", quantity="magnitude", db=True)


def assert_found(table: pd.DataFrame, truth, *, tol_m: float, tol_deg: float) -> None:
    assert list(table.columns) == list(morph.COLUMNS)
    for r0, a0 in truth:
        err_r = np.abs(table["range_m"].to_numpy() - r0)
        err_a = np.abs(table["angle_deg"].to_numpy() - a0)
        ok = (err_r <= tol_m) & (err_a <= tol_deg)
        assert ok.any(), f"no detection within {tol_m} m, {tol_deg} deg of {(r0, a0)}:\n{table}"


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    ds = synthetic_map()
    folder = tmp_path_factory.mktemp("morph")
    paths = [render_figure(ds, folder / f"rx{i}.png", rx=i) for i in range(4)]
    return ds, paths


# --- step 1: crop ------------------------------------------------------------------------------


def test_crop_plot_keeps_box_and_paints_over_frame(renders):
    _, paths = renders
    rgb = read_image(paths[0])
    crop, box = morph.crop_plot(rgb)
    assert box == find_plot_box(rgb)
    assert crop.shape == (box[1] - box[0], box[3] - box[2], 3)
    chroma = crop.max(axis=-1) - crop.min(axis=-1)
    # the frame (black, chroma 0) is gone from all four edges; parula pixels have chroma > 0.4
    for edge in (chroma[0], chroma[-1], chroma[:, 0], chroma[:, -1]):
        assert np.median(edge) > 0.4


def test_crop_plot_rejects_non_rgb():
    with pytest.raises(ValueError, match="RGB"):
        morph.crop_plot(np.zeros((20, 20)))


# --- step 2: per-channel masks -----------------------------------------------------------------


def test_otsu_on_bimodal_image():
    rng = np.random.default_rng(1)
    bright = np.broadcast_to(np.arange(40)[None, :] >= 25, (30, 40))
    img = np.where(bright, 0.8, 0.2) + rng.normal(0, 0.08, (30, 40))  # modes 0.2 and 0.8
    mask, t = morph.binarize(img, sigma_px=0)
    assert 0.35 < t < 0.65
    assert (mask != bright).sum() <= 2  # a 3.7-sigma noise outlier or two
    blurred_mask, t_blur = morph.binarize(img, sigma_px=1.1)
    assert 0.35 < t_blur < 0.65
    assert np.array_equal(blurred_mask, bright)  # the blur removes the outliers


def test_binarize_constant_image_is_empty():
    mask, t = morph.binarize(np.full((10, 10), 0.3))
    assert not mask.any() and np.isnan(t)


def test_inversion_rule_makes_foreground_the_minority():
    majority = np.ones((10, 10), bool)
    majority[:3] = False  # 70 white, 30 black
    out, inverted = morph.invert_if_majority(majority)
    assert inverted and int(out.sum()) == 30 and np.array_equal(out, ~majority)
    minority = ~majority
    out, inverted = morph.invert_if_majority(minority)
    assert not inverted and np.array_equal(out, minority)
    tie = np.zeros((10, 10), bool)
    tie[:5] = True
    assert morph.invert_if_majority(tie)[1] is False


def test_ellipse_footprint_sizes():
    fp = morph.ellipse_footprint(10, 10)
    assert fp.shape == (10, 10)
    assert np.array_equal(fp, fp[::-1]) and np.array_equal(fp, fp[:, ::-1])
    assert np.array_equal(fp, fp.T)
    assert not fp[0, 0] and fp[4:6].all()
    wide = morph.ellipse_footprint(3.2, 23.3)
    assert wide.shape == (3, 23) and wide[1].all()


@pytest.mark.parametrize("gap", [1, 2])
def test_closing_fills_a_small_gap(gap):
    m = np.zeros((40, 60), bool)
    m[10:30, 5:25] = True
    m[10:30, 25 + gap : 45 + gap] = True
    out = morph.close_mask(m, size_px=10)
    assert out[10:30, 25 : 25 + gap].all()
    assert out[m].all()  # closing is extensive
    assert not out[:5].any() and not out[35:].any()  # and does not grow outwards


def test_closing_keeps_a_wide_gap_open():
    m = np.zeros((40, 60), bool)
    m[10:30, 5:20] = True
    m[10:30, 35:50] = True
    out = morph.close_mask(m, size_px=10)
    assert not out[:, 21:34].any()


def test_remove_small_regions_threshold_150():
    m = np.zeros((60, 60), bool)
    m[2:12, 2:12] = True  # 100 px
    m[20:30, 20:40] = True  # 200 px
    m[45:55, 2:17] = True  # 150 px: kept (removed are those *under* 150)
    out = morph.remove_small(m, min_area_px=150)
    assert not out[2:12, 2:12].any()
    assert out[20:30, 20:40].all() and out[45:55, 2:17].all()


def test_remove_horizontal_lines():
    m = np.zeros((80, 120), bool)
    m[5:8, 10:70] = True  # 60 x 3 line: removed
    m[20:40, 40:60] = True  # 20 x 20 blob: kept
    m[50:53, 70:110] = True  # 40 x 3: within the width bound, kept
    m[10:75, 80:100] = True  # tall 20 x 65 region: kept
    out = morph.remove_horizontal_lines(m, width_px=46)
    assert not out[5:8].any()
    assert out[20:40, 40:60].all() and out[50:53, 70:110].all() and out[10:75, 80:100].all()
    wide_blob = np.zeros((80, 120), bool)
    wide_blob[10:40, 10:70] = True  # 60 x 30: wider than 46 and wider than tall -> a line
    assert not morph.remove_horizontal_lines(wide_blob).any()


def test_channel_masks_isolate_a_parula_target():
    img = np.empty((120, 160, 3))
    img[...] = PARULA_LOW
    img[30:90, 70:90] = PARULA_HIGH
    masks = morph.channel_masks(img)
    assert set(masks) == {"B", "G", "R"}
    target = np.zeros((120, 160), bool)
    target[30:90, 70:90] = True
    for mask in masks.values():
        # the blur rounds the rectangle's corners by a pixel; nothing else differs
        assert not (mask & ~target).any() and (target & ~mask).sum() <= 4


# --- step 3: best two channels ------------------------------------------------------------------


def test_combine_intersects_the_best_two_channels():
    grey = np.full((50, 50), 0.5)
    grey[:, :8] = 0.1  # a dark strip (blanked near range)
    grey[20:35, 20:30] = 0.9  # a bright target
    target = grey > 0.8
    strip = grey < 0.2
    r = target.copy()
    b = target | strip
    g = strip.copy()
    masks = {"B": b, "G": g, "R": r}
    # agreement (Jaccard) prefers B and G, which share the dark strip ...
    assert morph.best_pair(masks, rule="agreement") == ("B", "G")
    assert np.array_equal(morph.combine(masks, rule="agreement"), strip)
    # ... the default contrast rule keeps the channels whose foreground is bright
    assert morph.best_pair(masks, grey=grey) == ("B", "R")
    assert np.array_equal(morph.combine(masks, grey=grey), target)
    with pytest.raises(ValueError, match="grey"):
        morph.best_pair(masks)
    with pytest.raises(ValueError, match="rule"):
        morph.best_pair(masks, grey=grey, rule="best")
    with pytest.raises(ValueError, match="same shape"):
        morph.combine({"B": b, "G": g[:10]}, rule="agreement")


# --- step 4: receiver vote -----------------------------------------------------------------------


def test_vote_keeps_regions_seen_by_three_of_four_receivers():
    base = np.zeros((60, 60), bool)
    a, b = base.copy(), base.copy()
    a[5:20, 5:20] = True  # blob A
    b[35:50, 35:50] = True  # blob B
    shifted = np.zeros((60, 60), bool)
    shifted[8:23, 8:23] = True  # A, moved by 3 px: still a common area
    masks = [a | b, a | b, shifted, base]  # A in 3 receivers, B in 2
    labels, receivers = morph.vote(masks, min_receivers=3)
    assert int(labels.max()) == 1 and receivers.tolist() == [3]
    assert not labels[35:50, 35:50].any()
    assert np.array_equal(labels > 0, a | shifted)  # the union of the kept contours
    labels2, receivers2 = morph.vote(masks, min_receivers=2)
    assert int(labels2.max()) == 2 and sorted(receivers2.tolist()) == [2, 3]
    with pytest.raises(ValueError, match="min_receivers"):
        morph.vote(masks, min_receivers=5)
    with pytest.raises(ValueError, match="same shape"):
        morph.vote([a, a[:30]])


# --- steps 5-6: count selection and centroids ---------------------------------------------------


def test_select_count_keeps_the_largest():
    lab = np.zeros((30, 30), int)
    lab[0:3, 0:3] = 1
    lab[10:20, 10:20] = 2
    lab[0:5, 20:25] = 3
    out, rx = morph.select_count(lab, known_count=2, receivers=np.array([4, 4, 4]))
    assert sorted(np.unique(out).tolist()) == [0, 1, 2]
    assert (out == 1).sum() == 100 and (out == 2).sum() == 25
    # more receivers beats a larger area
    out, rx = morph.select_count(lab, known_count=1, receivers=np.array([4, 3, 3]))
    assert (out == 1).sum() == 9 and rx.tolist() == [4]
    assert morph.select_count(lab, known_count=None)[0].max() == 3


def test_centroid_of_a_rectangle_and_physical_mapping():
    m = np.zeros((180, 270), bool)
    m[40:61, 100:131] = True  # rows 40..60, cols 100..130: mean index (50, 115)
    c = morph.centroids(m, range_extent=(0.0, 27.0), angle_extent=(0.0, 180.0))
    row = c.iloc[0]
    assert row["row_px"] == 50.5  # continuous coordinates: index + 0.5, exactly the centre
    assert row["col_px"] == 115.5
    assert row["area_px"] == 21 * 31
    assert row["range_m"] == pytest.approx(115.5 / 270 * 27.0)
    assert row["angle_deg"] == pytest.approx(50.5)
    # reversed extents (angle growing upwards) map the same pixel the other way round
    c2 = morph.centroids(m, range_extent=(27.0, 0.0), angle_extent=(180.0, 0.0))
    assert c2["range_m"].iloc[0] == pytest.approx(27.0 - row["range_m"])
    assert c2["angle_deg"].iloc[0] == pytest.approx(180.0 - 50.5)
    # intensity weights pull the centroid towards the heavy side
    w = np.zeros(m.shape)
    w[40:61, 100:131] = 1.0
    w[40:61, 130] = 100.0
    assert morph.centroids(m, weights=w)["col_px"].iloc[0] > 125.0
    assert morph.centroids(np.zeros((5, 5), bool)).empty


def test_paper_pixel_sizes_at_the_assumed_scale():
    p = morph.MorphParams()
    px = p.to_pixels(px_per_m=morph.PAPER_PX_PER_M, px_per_deg=morph.PAPER_PX_PER_DEG)
    assert px == morph.PixelParams()  # 1.1 px blur, 10x10 ellipse, 150 px^2, 46 px, aspect 1
    # the group's figure: 626 px over 26.1 m, 428 px over 180 deg
    assert p.closing_m == pytest.approx(10 * 26.1 / 626)
    assert p.closing_deg == pytest.approx(10 * 180 / 428)
    assert p.min_area_m_deg == pytest.approx(150 * 26.1 / 626 * 180 / 428)
    assert p.line_width_m == pytest.approx(46 * 26.1 / 626)
    double = p.to_pixels(px_per_m=2 * morph.PAPER_PX_PER_M, px_per_deg=morph.PAPER_PX_PER_DEG)
    assert double.closing_px == (10.0, 20.0) and double.min_area_px == 300.0
    assert double.line_width_px == 92.0 and double.line_aspect == 2.0


# --- the whole chain -----------------------------------------------------------------------------


def test_detect_image_on_four_synthetic_renders(renders):
    _, paths = renders
    t = morph.detect_image(paths, range_extent=RANGE_EXTENT, angle_extent=ANGLE_EXTENT)
    assert len(t) == 3
    assert_found(t, BLOBS, tol_m=0.5, tol_deg=3.0)
    assert (t["receivers"] == 4).all()
    assert t.attrs["min_receivers"] == 3


def test_detect_image_on_one_render_array(renders):
    _, paths = renders
    rgb = (read_image(paths[1]) * 255).round().astype(np.uint8)
    t = morph.detect_image(rgb, range_extent=RANGE_EXTENT, angle_extent=ANGLE_EXTENT)
    assert len(t) == 3
    assert_found(t, BLOBS, tol_m=0.5, tol_deg=3.0)
    assert (t["receivers"] == 1).all()


def test_detect_map_on_the_numeric_map(renders):
    ds, _ = renders
    t = morph.detect_map(ds)
    assert len(t) == 3
    assert_found(t, BLOBS, tol_m=0.5, tol_deg=3.0)
    assert (t["receivers"] == 4).all()
    # linear power in, with a cell of -inf dB: same answer
    lin = make_map(
        10 ** (ds["intensity"].to_numpy() / 10),
        ANG,
        RNG,
        mode="magnitude",
        quantity="power",
        db=False,
    )
    lin["intensity"][0, 0, 0] = 0.0
    assert_found(morph.detect_map(lin), BLOBS, tol_m=0.5, tol_deg=3.0)


def test_known_count_keeps_the_largest_blobs():
    widths = [(0.35, 8.0), (0.5, 12.0), (0.4, 6.5)]
    ds = synthetic_map(n_rx=1, widths=widths)
    t = morph.detect_map(ds)
    assert len(t) == 3
    two = morph.detect_map(ds, known_count=2)
    assert len(two) == 2
    assert_found(two, BLOBS[:2], tol_m=0.5, tol_deg=3.0)


def test_empty_maps_give_empty_tables():
    const = make_map(
        np.full((2, 80, 40), -30.0),
        ANG[:80],
        RNG[:40],
        mode="magnitude",
        quantity="magnitude",
        db=True,
    )
    zeros = make_map(
        np.zeros((1, 80, 40)), ANG[:80], RNG[:40], mode="magnitude", quantity="power", db=False
    )
    for ds in (const, zeros):
        t = morph.detect_map(ds)
        assert t.empty and list(t.columns) == list(morph.COLUMNS)
    img = np.ones((100, 120, 3))
    img[10:90, 10:110] = PARULA_LOW
    t = morph.detect_image(img, range_extent=(0, 10), angle_extent=(0, 180))
    assert t.empty and list(t.columns) == list(morph.COLUMNS)


def test_bad_inputs_give_clear_errors(renders):
    ds, paths = renders
    with pytest.raises(ValueError, match="range_extent is required"):
        morph.detect_image(paths[0], angle_extent=ANGLE_EXTENT)
    with pytest.raises(ValueError, match="angle_extent is required"):
        morph.detect_image(paths[0], range_extent=RANGE_EXTENT)
    with pytest.raises(ValueError, match="distinct"):
        morph.detect_image(paths[0], range_extent=(1, 1), angle_extent=ANGLE_EXTENT)
    with pytest.raises(ValueError, match="shape"):
        morph.detect_image(np.zeros((50, 50)), range_extent=(0, 1), angle_extent=(0, 1))
    with pytest.raises(ValueError, match=r"images\[0\].*RGB"):
        morph.detect_image([np.zeros((50, 50, 2))], range_extent=(0, 1), angle_extent=(0, 1))
    with pytest.raises(FileNotFoundError):
        morph.detect_image("/nonexistent/figure.png", range_extent=(0, 1), angle_extent=(0, 1))
    with pytest.raises(TypeError, match="unknown parameter"):
        morph.detect_map(ds, sigma=2.0)
    with pytest.raises(ValueError, match="closing_m"):
        morph.detect_map(ds, closing_m=-1.0)
    with pytest.raises(ValueError, match="known_count"):
        morph.detect_map(ds, known_count=0)
    with pytest.raises(ValueError, match="min_receivers"):
        morph.detect_map(ds, min_receivers=5)
    with pytest.raises(TypeError, match="xarray.Dataset"):
        morph.detect_map(np.zeros((1, 10, 10)))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="2-D"):
        morph.centroids(np.zeros((3, 3, 3), bool))


# --- the real AWR1843 figure ---------------------------------------------------------------------

CASE_A_VISIBLE = [(7.0, 30.0), (9.0, 60.0), (11.0, 90.0), (13.0, 120.0)]


def test_real_case_a_persons_found(shared_data):
    path = shared_data / "awr1843-rotating" / "case_a_heatm.jpg"
    assert path.is_file(), f"{path} is missing"
    t = morph.detect_image(path, range_extent=(-0.1042, 26.1042), angle_extent=(0.1807, 180.0294))
    assert_found(t, CASE_A_VISIBLE, tol_m=0.6, tol_deg=5.0)
    # at most one extra detection (measured: one, at the near-range edge, 5.5 m and 3.6 deg)
    assert len(t) <= len(CASE_A_VISIBLE) + 1
    four = morph.detect_image(
        path, range_extent=(-0.1042, 26.1042), angle_extent=(0.1807, 180.0294), known_count=4
    )
    assert len(four) == 4
    assert_found(four, CASE_A_VISIBLE, tol_m=0.6, tol_deg=5.0)
