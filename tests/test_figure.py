"""Tests for rotsim.io.figure: render known maps with matplotlib, read them back."""

from __future__ import annotations

import doctest
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from PIL import Image

from rotsim.dataset import check_map
from rotsim.io import figure as fig_io

VMIN, VMAX = 40.0, 55.0
RANGE_EXTENT = (0.0, 24.0)
ANGLE_EXTENT = (0.0, 180.0)  # top, bottom
N_ANGLE, N_RANGE = 9, 12


def known_map(seed: int = 7) -> np.ndarray:
    """A coarse block map (angle x range) covering the whole colour range."""
    rng = np.random.default_rng(seed)
    vals = rng.permutation(np.linspace(0.0, 1.0, N_ANGLE * N_RANGE)).reshape(N_ANGLE, N_RANGE)
    return VMIN + vals * (VMAX - VMIN)


def render(
    tmp_path: Path,
    *,
    cmap: str = "viridis",
    fmt: str = "png",
    colorbar: bool = True,
    name: str = "fig",
) -> dict:
    """Save a MATLAB-like range-angle figure; return the path and the true pixel boxes."""
    data = known_map()
    fig = Figure(figsize=(6.4, 4.2), dpi=100)
    ax = fig.add_axes((0.12, 0.14, 0.66, 0.76))
    cm = ListedColormap(fig_io.colormap_table("parula", n=256)) if cmap == "parula" else cmap
    im = ax.imshow(
        data,
        cmap=cm,
        vmin=VMIN,
        vmax=VMAX,
        aspect="auto",
        interpolation="nearest",
        extent=(RANGE_EXTENT[0], RANGE_EXTENT[1], ANGLE_EXTENT[1], ANGLE_EXTENT[0]),
    )
    ax.set_xticks([4, 8, 12, 16, 20])
    ax.set_yticks([30, 60, 90, 120, 150])
    ax.set_xlabel("Range (m)")
    ax.set_ylabel("angle (degree)")
    ax.set_title("3D plot of a test map")
    cax = None
    if colorbar:
        cax = fig.add_axes((0.82, 0.14, 0.035, 0.76))
        fig.colorbar(im, cax=cax)
    path = tmp_path / f"{name}.{fmt}"
    if fmt == "jpg":
        fig.savefig(path, dpi=100, pil_kwargs={"quality": 90})
    else:
        fig.savefig(path, dpi=100)
    height = fig.canvas.get_width_height()[1]

    def box_of(axes) -> tuple[float, float, float, float]:
        bb = axes.get_window_extent()
        return (height - bb.y1, height - bb.y0, bb.x0, bb.x1)

    xt = [float(ax.transData.transform((x, 0.0))[0]) for x in ax.get_xticks()]
    yt = [float(height - ax.transData.transform((0.0, y))[1]) for y in ax.get_yticks()]
    return {
        "path": path,
        "data": data,
        "box": box_of(ax),
        "bar": None if cax is None else box_of(cax),
        "xticks_px": xt,
        "yticks_px": yt,
    }


def true_values(ds, data: np.ndarray, margin_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The known value at each read pixel centre, and a mask of pixels clear of cell edges."""
    angle = ds["angle_deg"].values
    rng = ds["range_m"].values
    cell_a = (ANGLE_EXTENT[1] - ANGLE_EXTENT[0]) / N_ANGLE
    cell_r = (RANGE_EXTENT[1] - RANGE_EXTENT[0]) / N_RANGE
    ia = np.clip(np.floor(angle / cell_a).astype(int), 0, N_ANGLE - 1)
    ir = np.clip(np.floor(rng / cell_r).astype(int), 0, N_RANGE - 1)
    px_a = abs(angle[1] - angle[0])
    px_r = abs(rng[1] - rng[0])
    da = np.abs((angle / cell_a) - np.round(angle / cell_a)) * cell_a / px_a
    dr = np.abs((rng / cell_r) - np.round(rng / cell_r)) * cell_r / px_r
    clear = (da[:, None] > margin_px) & (dr[None, :] > margin_px)
    return data[np.ix_(ia, ir)], clear


@pytest.mark.parametrize(
    ("cmap", "fmt", "tol_median", "tol_p95"),
    [
        ("viridis", "png", 0.005, 0.015),
        ("parula", "png", 0.005, 0.015),
        ("viridis", "jpg", 0.015, 0.04),
        ("parula", "jpg", 0.015, 0.04),
    ],
)
def test_round_trip_values(tmp_path, cmap, fmt, tol_median, tol_p95):
    """Tolerances, as fractions of the colour range, on pixels 2 px clear of cell edges.

    PNG: median 0.5 %, 95th percentile 1.5 %, every cell's median 1 % (measured: about 0.1 %,
    0.4 %, 0.6 %). JPEG quality 90: median 1.5 %, 95th percentile 4 %, cells 2 % (measured:
    about 0.25 %, 1 %, 1.1 %).
    """
    fig = render(tmp_path, cmap=cmap, fmt=fmt)
    ds = fig_io.read_figure(
        fig["path"],
        range_extent=RANGE_EXTENT,
        angle_extent=ANGLE_EXTENT,
        value_range=(VMIN, VMAX),
    )
    check_map(ds)
    assert ds.attrs["mode"] == "figure"
    assert ds.attrs["quantity"] == "magnitude"
    assert ds.attrs["db"] == 1
    truth, clear = true_values(ds, fig["data"])
    got = ds["intensity"].values[0]
    ok = clear & np.isfinite(got)
    assert ok.sum() > 0.7 * clear.sum()  # few pixels lost to the colour-distance test
    err = np.abs(got[ok] - truth[ok]) / (VMAX - VMIN)
    assert np.median(err) < tol_median
    assert np.percentile(err, 95) < tol_p95
    # per-cell medians: every one of the 108 cells, extremes included, within 1 % / 2 %
    ia = np.floor(ds["angle_deg"].values / (180.0 / N_ANGLE)).astype(int)
    ir = np.floor(ds["range_m"].values / (24.0 / N_RANGE)).astype(int)
    worst = 0.0
    for i in range(N_ANGLE):
        for j in range(N_RANGE):
            cell = ok & (ia[:, None] == i) & (ir[None, :] == j)
            worst = max(worst, abs(np.median(got[cell]) - fig["data"][i, j]) / (VMAX - VMIN))
    assert worst < (0.01 if fmt == "png" else 0.02)
    cfg = json.loads(ds.attrs["config"])
    assert cfg["colormap"] == "colour bar"
    assert cfg["value_range"] == [VMIN, VMAX]
    assert cfg["source"] == str(fig["path"])
    assert cfg["colorbar_box"] is not None


@pytest.mark.parametrize("fmt", ["png", "jpg"])
def test_plot_box_and_colorbar_match_axes(tmp_path, fmt):
    """Detected boxes lie within 2 px of matplotlib's own axes extents."""
    fig = render(tmp_path, fmt=fmt)
    rgb = fig_io.read_image(fig["path"])
    box = fig_io.find_plot_box(rgb)
    np.testing.assert_allclose(box, fig["box"], atol=2.0)
    bar = fig_io.find_colorbar(rgb, box)
    assert bar is not None
    np.testing.assert_allclose(bar, fig["bar"], atol=2.0)


def test_coordinates_follow_extents(tmp_path):
    fig = render(tmp_path)
    ds = fig_io.read_figure(fig["path"], range_extent=RANGE_EXTENT, angle_extent=ANGLE_EXTENT)
    angle = ds["angle_deg"].values
    rng = ds["range_m"].values
    nrow, ncol = ds["intensity"].shape[1:]
    assert angle.shape == (nrow,) and rng.shape == (ncol,)
    np.testing.assert_allclose(angle[0], 0.5 * 180.0 / nrow)
    np.testing.assert_allclose(angle[-1], 180.0 - 0.5 * 180.0 / nrow)
    np.testing.assert_allclose(rng[0], 0.5 * 24.0 / ncol)
    assert np.all(np.diff(angle) > 0) and np.all(np.diff(rng) > 0)


def test_ticks_found_at_matplotlib_positions(tmp_path):
    fig = render(tmp_path)
    rgb = fig_io.read_image(fig["path"])
    box = fig_io.find_plot_box(rgb)
    xt = fig_io.find_ticks(rgb, box, side="bottom")
    yt = fig_io.find_ticks(rgb, box, side="left")
    np.testing.assert_allclose(xt, fig["xticks_px"], atol=1.0)
    np.testing.assert_allclose(yt, fig["yticks_px"], atol=1.0)
    intercept, slope, rms = fig_io.fit_tick_axis(xt, np.array([4.0, 8.0, 12.0, 16.0, 20.0]))
    assert rms < 0.5
    # the range at the box edges from the ticks agrees with the true extent within ~1 px
    px = 24.0 / (fig["box"][3] - fig["box"][2])
    assert abs(intercept + slope * box[2] - 0.0) < 2 * px
    assert abs(intercept + slope * box[3] - 24.0) < 2 * px


def test_unnormalised_values_and_auto_builtin_without_colorbar(tmp_path):
    fig = render(tmp_path, colorbar=False)
    ds = fig_io.read_figure(fig["path"], range_extent=RANGE_EXTENT, angle_extent=ANGLE_EXTENT)
    cfg = json.loads(ds.attrs["config"])
    assert cfg["colorbar_box"] is None
    assert "viridis" in cfg["colormap"]
    assert cfg["value_range"] is None
    assert "normalised" in ds.attrs["value_scale"]
    got = ds["intensity"].values[0]
    assert np.nanmin(got) >= 0.0 and np.nanmax(got) <= 1.0
    truth, clear = true_values(ds, fig["data"])
    ok = clear & np.isfinite(got)
    err = np.abs(got[ok] - (truth[ok] - VMIN) / (VMAX - VMIN))
    assert np.percentile(err, 95) < 0.015
    with pytest.raises(ValueError, match="no colour bar"):
        fig_io.read_figure(
            fig["path"], range_extent=RANGE_EXTENT, angle_extent=ANGLE_EXTENT, colormap="bar"
        )


def test_named_builtin_table(tmp_path):
    fig = render(tmp_path, cmap="parula")
    ds = fig_io.read_figure(
        fig["path"],
        range_extent=RANGE_EXTENT,
        angle_extent=ANGLE_EXTENT,
        value_range=(VMIN, VMAX),
        colormap="parula",
    )
    truth, clear = true_values(ds, fig["data"])
    got = ds["intensity"].values[0]
    ok = clear & np.isfinite(got)
    assert np.percentile(np.abs(got[ok] - truth[ok]) / (VMAX - VMIN), 95) < 0.015


def test_otsu_on_known_bimodal_histogram():
    rng = np.random.default_rng(3)
    n = 200 * 200
    dark = rng.random(n) < 0.3
    grey = np.where(dark, rng.normal(0.3, 0.04, n), rng.normal(0.85, 0.04, n))
    img = np.repeat(np.clip(grey, 0, 1).reshape(200, 200, 1), 3, axis=2)
    mask, t = fig_io.foreground_mask(img)
    # the two modes are 0.55 apart and 14 sigma apart: the threshold sits in the valley
    assert 0.45 < t < 0.70
    assert np.mean(mask == dark.reshape(200, 200)) > 0.999


def test_otsu_keeps_bright_colourful_pixels():
    img = np.ones((50, 50, 3))
    img[10:40, 10:40] = [0.2, 0.3, 0.7]
    img[20:25, 10:40] = [0.98, 0.98, 0.05]  # parula yellow: bright but coloured
    mask, _ = fig_io.foreground_mask(img)
    assert mask[10:40, 10:40].all() and not mask[:10].any()
    assert fig_io.find_plot_box(img) == (10, 40, 10, 40)


def test_invert_colormap_exact_and_between_entries():
    table = fig_io.colormap_table("parula", n=64)
    vals = fig_io.invert_colormap(table, table)
    np.testing.assert_allclose(vals, np.linspace(0, 1, 64), atol=1e-9)
    mid = 0.5 * (table[10] + table[11])
    assert abs(float(fig_io.invert_colormap(mid, table)) - 10.5 / 63) < 1e-6
    v, d = fig_io.invert_colormap(np.array([[0.0, 0.0, 0.0]]), table, return_distance=True)
    assert d[0] > 0.3
    u8 = (table * 255).round().astype(np.uint8)
    np.testing.assert_allclose(fig_io.invert_colormap(u8, table), np.linspace(0, 1, 64), atol=0.01)


@pytest.mark.parametrize("frame", [False, True])
def test_sample_colorbar_top_is_max(frame):
    img = np.ones((120, 30, 3))
    table = fig_io.colormap_table("jet", n=100)
    img[10:110, 10:20] = table[::-1][:, None, :]
    if frame:
        img[9, 9:21] = img[110, 9:21] = 0.0
        img[9:111, 9] = img[9:111, 20] = 0.0
    box = (9, 111, 9, 21) if frame else (10, 110, 10, 20)
    colours, values = fig_io.sample_colorbar(img, box)
    assert np.all(np.diff(values) > 0)
    # within ~1.5 table steps (the row next to a frame is dropped as a possible blend)
    np.testing.assert_allclose(colours[-1], table[-1], atol=0.06)
    np.testing.assert_allclose(colours[0], table[0], atol=0.06)
    assert values[-1] > 0.98 and values[0] < 0.02
    got = fig_io.invert_colormap(table, colours, values=values)
    # positions are relative to the box given, frame included (the frame marks the limits)
    j = np.arange(100)
    expected = (j + 1.5) / 102 if frame else (j + 0.5) / 100
    np.testing.assert_allclose(got, expected, atol=0.012)


def test_builtin_tables():
    for name in fig_io.BUILTIN_COLORMAPS:
        t = fig_io.colormap_table(name, n=32)
        assert t.shape == (32, 3) and t.min() >= 0 and t.max() <= 1
    np.testing.assert_allclose(fig_io.colormap_table("parula", n=64), fig_io.PARULA_64)
    with pytest.raises(ValueError, match="unknown colour map"):
        fig_io.colormap_table("hot")


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        fig_io.read_figure(tmp_path / "nope.png", range_extent=(0, 1), angle_extent=(0, 1))
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"this is not an image")
    with pytest.raises(ValueError, match="not a readable image"):
        fig_io.read_figure(bad, range_extent=(0, 1), angle_extent=(0, 1))
    fig = render(tmp_path)
    with pytest.raises(ValueError, match="range_extent is required"):
        fig_io.read_figure(fig["path"], angle_extent=(0, 180))
    with pytest.raises(ValueError, match="angle_extent is required"):
        fig_io.read_figure(fig["path"], range_extent=(0, 24))
    with pytest.raises(ValueError, match="distinct"):
        fig_io.read_figure(fig["path"], range_extent=(1, 1), angle_extent=(0, 180))
    blank = tmp_path / "blank.png"
    Image.new("RGB", (64, 48), (255, 255, 255)).save(blank)
    with pytest.raises(ValueError, match="no plot box found"):
        fig_io.read_figure(blank, range_extent=(0, 1), angle_extent=(0, 1))
    grey = np.ones((40, 40))
    with pytest.raises(ValueError, match="greyscale"):
        fig_io.find_plot_box(grey)


def test_docstring_examples_run():
    result = doctest.testmod(fig_io, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_one_colour_block_is_no_colour_bar(tmp_path):
    """Regression (tests/test_properties_files.py, any image read or refused): a tall block of
    one colour right of the plot box was taken for a colour bar, and its one-colour table
    failed invert_colormap with "colour table must have shape (n >= 2, 3)", naming no file.
    It is no colour bar: colormap="auto" falls back to the built-in tables, "bar" refuses."""
    img = np.full((60, 90, 3), 255, np.uint8)
    img[10:50, 5:60] = (40, 90, 200)
    img[10:50, 70:76] = (200, 180, 30)
    path = tmp_path / "one.png"
    Image.fromarray(img).save(path)
    ds = fig_io.read_figure(path, range_extent=(0, 1), angle_extent=(0, 1))
    cfg = json.loads(ds.attrs["config"])
    assert cfg["colorbar_box"] is None and cfg["colormap"].startswith("builtin:")
    with pytest.raises(fig_io.FigureError, match=r"one.png.*no colour bar.*is one colour"):
        fig_io.read_figure(path, range_extent=(0, 1), angle_extent=(0, 1), colormap="bar")
