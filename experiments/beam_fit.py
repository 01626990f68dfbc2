"""Fit rotsim's azimuth beam width to the persons in the real AWR1843 map (case a).

Run as ``python -m experiments.beam_fit``. It reads ``awr1843-rotating/case_a_heatm.jpg`` from
the folder named by the environment variable ``ROTSIM_DATA`` (default ``<repo>/../shared/data``;
the image is not redistributed with rotsim), recovers the numeric dB map with
:func:`rotsim.io.figure.read_figure`, calibrates the axes and the colour bar from the figure's
own tick marks, and fits, across the angular profiles of each person's range cells::

    |m(theta)|^2 = F^2 + A^2 G(theta - theta0)^2,   y = 10 log10 |m|^2  (dB),

with the one-way power pattern ``G = exp(-4 ln2 theta^2 / hpbw^2)`` (Tx = Rx, so the magnitude
follows ``G`` and the -6.02 dB full width of the magnitude-dB profile is ``hpbw``), free ``F`` and
``A`` per range cell, free ``theta0`` per person and ``hpbw`` shared; then the same per person, a
``cos^q`` alternative, an extended-target variant and a moving-block bootstrap for the interval.

Outputs (each written atomically: temporary file, then ``os.replace``):
``rotsim/data/beam_fit.json`` and ``docs/beam_fit.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

from rotsim.atomic import atomic_path
from rotsim.io import figure as fig_io


def _write_bytes(path: Path, payload: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)


REPO = Path(__file__).resolve().parents[1]
IMAGE = Path("awr1843-rotating") / "case_a_heatm.jpg"
SOURCE = (
    "case_a_heatm.jpg (MATLAB render, parula, dB of unnormalised magnitude) from the public "
    "GitHub repository prabhatrai111/Rotating-FMCW-Radar, blob "
    "a18482fb6eef0fb3ea0ab055a377924cec6a1fc8; read from $ROTSIM_DATA/awr1843-rotating/, "
    "not redistributed"
)
# Ground truth of case a (cases.csv); the person at (5 m, 0 deg) is hidden in the blanked strip.
PERSONS = ((7.0, 30.0), (9.0, 60.0), (11.0, 90.0), (13.0, 120.0))
# Tick labels as printed on the figure (read by eye; the tick *positions* are measured).
X_TICK_LABELS = (5.0, 10.0, 15.0, 20.0, 25.0)  # the "0" tick sits in the box corner
Y_TICK_LABELS = (20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 140.0, 160.0)  # 0 and 180: corners
BAR_TICK_LABELS = (52.0, 51.0, 50.0, 49.0, 48.0, 47.0)  # top to bottom
PERSON_WIDTH_M = 0.5
HALF_WINDOW_DEG = 50.0
CELL_COLS = 4  # image columns per range cell (about 0.17 m); the cell value is their median
MAX_COLOR_DISTANCE = 0.10
CENSOR_FRACTION = 0.005  # within 0.5 % of the colour bar's ends counts as clipped
FOUR_LN2 = 4.0 * math.log(2.0)
DB = 10.0 / math.log(10.0)
# variance of a uniform distribution of width w, in units of w^2, times 16 ln2: the power
# pattern G^2 has sigma^2 = hpbw^2 / (16 ln2), so hpbw_apparent^2 = hpbw^2 + 16 ln2 w^2 / 12
EXTENT_COEF = 16.0 * math.log(2.0) / 12.0


def data_root() -> Path:
    """The shared data folder: ``$ROTSIM_DATA`` or ``<repo>/../shared/data``."""
    return Path(os.environ.get("ROTSIM_DATA", REPO.parent / "shared" / "data"))


# --------------------------------------------------------------------------------------------
# axes and colour-bar calibration from the figure's tick marks


def calibrate(rgb: np.ndarray) -> dict[str, Any]:
    """Plot box, colour bar and the linear pixel-to-value maps measured from the tick marks."""
    box = fig_io.find_plot_box(rgb)
    bar = fig_io.find_colorbar(rgb, box)
    if bar is None:
        raise RuntimeError("no colour bar found right of the plot box")
    out: dict[str, Any] = {"plot_box": list(box), "colorbar_box": list(bar)}

    def axis(ticks: np.ndarray, labels: Sequence[float], name: str) -> tuple[float, float, float]:
        if len(ticks) != len(labels):
            raise RuntimeError(
                f"{name}: found {len(ticks)} tick marks at {ticks.tolist()}, expected "
                f"{len(labels)} for labels {list(labels)}"
            )
        return fig_io.fit_tick_axis(ticks, np.asarray(labels))

    x_ticks = fig_io.find_ticks(rgb, box, side="bottom")
    y_ticks = fig_io.find_ticks(rgb, box, side="left")
    b_ticks = fig_io.find_ticks(rgb, bar, side="right")
    xi, xs, xr = axis(x_ticks, X_TICK_LABELS, "range axis")
    yi, ys, yr = axis(y_ticks, Y_TICK_LABELS, "angle axis")
    bi, bs, br = axis(b_ticks, BAR_TICK_LABELS, "colour bar")
    r0, r1, c0, c1 = box
    out["range_extent"] = [round(xi + xs * c0, 4), round(xi + xs * c1, 4)]
    out["angle_extent"] = [round(yi + ys * r0, 4), round(yi + ys * r1, 4)]
    out["value_range"] = [round(bi + bs * bar[1], 4), round(bi + bs * bar[0], 4)]
    out["ticks"] = {
        "range_px": x_ticks.tolist(),
        "angle_px": y_ticks.tolist(),
        "colorbar_px": b_ticks.tolist(),
        "px_per_m": round(1.0 / xs, 4),
        "range_zero_px": round(-xi / xs, 3),
        "px_per_deg": round(1.0 / ys, 4),
        "angle_zero_px": round(-yi / ys, 3),
        "px_per_db": round(-1.0 / bs, 3),
        "rms_px": {"range": round(xr, 3), "angle": round(yr, 3), "colorbar": round(br, 3)},
    }
    return out


# --------------------------------------------------------------------------------------------
# profiles


@dataclasses.dataclass
class Person:
    """One person's angular profiles: ``y[row, cell]`` in dB (NaN: unusable pixel)."""

    range_m: float
    angle_deg: float
    theta: np.ndarray  # (rows,) deg
    y: np.ndarray  # (rows, cells) dB
    cell_range_m: np.ndarray  # (cells,)
    censored: int

    @property
    def width_deg(self) -> float:
        return math.degrees(2.0 * math.atan(PERSON_WIDTH_M / 2.0 / self.range_m))


def extract_person(
    values: np.ndarray,
    angle: np.ndarray,
    rng: np.ndarray,
    value_range: Sequence[float],
    target: tuple[float, float],
    *,
    half_window_deg: float = HALF_WINDOW_DEG,
    cell_cols: int = CELL_COLS,
) -> Person:
    """Range cells over a person and their angular profiles within +-half_window of it.

    The range window is the contiguous run of columns around the target whose contrast (80th
    percentile within +-15 deg of the nominal angle minus the median 35-60 deg away) is at least
    half of the best column's contrast; the columns are grouped into cells of ``cell_cols`` and
    each cell's value per angle row is the median over its columns (this also removes the dotted
    mesh-edge artefacts of MATLAB's surface rendering). Pixels within 0.5 % of the colour bar's
    ends are censored (clipped by the colour scale) and dropped.
    """
    r_t, a_t = target
    lo, hi = value_range
    tol = CENSOR_FRACTION * (hi - lo)
    vals = values.copy()
    clipped = (vals <= lo + tol) | (vals >= hi - tol)
    vals[clipped] = np.nan
    cols = np.flatnonzero(np.abs(rng - r_t) < 1.6)
    core = np.abs(angle - a_t) < 15.0
    ring = (np.abs(angle - a_t) > 35.0) & (np.abs(angle - a_t) < 60.0)
    sub = vals[:, cols]
    contrast = np.nanpercentile(sub[core], 80, axis=0) - np.nanmedian(sub[ring], axis=0)
    best = int(np.nanargmax(contrast))
    keep = contrast >= 0.5 * contrast[best]
    first = best
    while first > 0 and keep[first - 1]:
        first -= 1
    last = best
    while last < len(cols) - 1 and keep[last + 1]:
        last += 1
    sel = cols[first : last + 1]
    rows = np.flatnonzero(
        (np.abs(angle - a_t) <= half_window_deg) & np.isfinite(vals[:, sel]).any(axis=1)
    )
    n_cells = len(sel) // cell_cols
    start = sel[0] + (len(sel) - n_cells * cell_cols) // 2
    ys, rs = [], []
    for k in range(n_cells):
        cc = np.arange(start + k * cell_cols, start + (k + 1) * cell_cols)
        block = vals[np.ix_(rows, cc)]
        good = np.isfinite(block).sum(axis=1) >= (cell_cols + 1) // 2
        med = np.full(len(rows), np.nan)
        med[good] = np.nanmedian(block[good], axis=1)
        ys.append(med)
        rs.append(float(np.mean(rng[cc])))
    window = np.ix_(rows, np.arange(start, start + n_cells * cell_cols))
    return Person(
        range_m=r_t,
        angle_deg=a_t,
        theta=angle[rows],
        y=np.stack(ys, axis=1),
        cell_range_m=np.asarray(rs),
        censored=int(clipped[window].sum()),
    )


# --------------------------------------------------------------------------------------------
# models: y = 10 log10(F^2 + A^2 g),  g = G^2 (two-way power pattern)


def g_gauss(delta: np.ndarray, hpbw: float) -> np.ndarray:
    """Two-way power pattern for a Gaussian one-way power pattern of half-power width hpbw."""
    return np.exp(-2.0 * FOUR_LN2 * (delta / hpbw) ** 2)


def g_cosq(delta: np.ndarray, q: float) -> np.ndarray:
    """Two-way power pattern ``cos^(2q)`` for a one-way power pattern ``cos^q`` (0 past 90)."""
    c = np.clip(np.cos(np.deg2rad(delta)), 1e-300, 1.0)
    return np.where(np.abs(delta) < 90.0, np.exp(2.0 * q * np.log(c)), 0.0)


def cosq_hpbw(q: float) -> float:
    """Full half-power width (deg) of the one-way power pattern ``cos^q``."""
    return 2.0 * math.degrees(math.acos(2.0 ** (-1.0 / q)))


@dataclasses.dataclass
class Fit:
    shape: np.ndarray  # shared shape parameter(s): hpbw per group (deg) or q
    theta0: np.ndarray  # per person
    f_db: list[np.ndarray]  # per person, per cell: 10 log10 F^2
    a_db: list[np.ndarray]  # per person, per cell: 10 log10 A^2
    rss: float
    n: int
    residuals: list[np.ndarray]  # per person (rows, cells), NaN where no data
    fitted: list[np.ndarray]

    @property
    def rms(self) -> float:
        return math.sqrt(self.rss / self.n)


def _pattern(kind: str) -> Callable[[np.ndarray, float], np.ndarray]:
    return g_gauss if kind in ("gauss", "gauss_extent") else g_cosq


def _effective_shape(kind: str, shape: float, person: Person) -> float:
    if kind == "gauss_extent":
        return math.sqrt(shape**2 + EXTENT_COEF * person.width_deg**2)
    return shape


def fit_model(
    persons: Sequence[Person],
    *,
    kind: str = "gauss",
    shared: bool = True,
    ys: Sequence[np.ndarray] | None = None,
    start: Fit | None = None,
    fixed_shape: float | None = None,
) -> Fit:
    """Least-squares fit of the power-sum model to the persons' profiles (dB residuals).

    ``kind`` is ``"gauss"``, ``"gauss_extent"`` (each person an incoherent uniform strip of
    ``PERSON_WIDTH_M``, which widens the apparent power pattern) or ``"cosq"``. With ``shared``
    the shape parameter is common to all persons, else one per person. ``fixed_shape`` holds it
    fixed (profile likelihood).
    """
    pattern = _pattern(kind)
    data = [p.y for p in persons] if ys is None else list(ys)
    masks = [np.isfinite(y) for y in data]
    n_cells = [y.shape[1] for y in data]
    n_shape = 0 if fixed_shape is not None else (1 if shared else len(persons))
    n_p = len(persons)
    offs = np.cumsum([0] + [2 * c for c in n_cells])
    n_par = n_shape + n_p + int(offs[-1])

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
        if fixed_shape is not None:
            shape = np.full(n_p, fixed_shape)
        elif shared:
            shape = np.full(n_p, x[0])
        else:
            shape = x[:n_p]
        th0 = x[n_shape : n_shape + n_p]
        base = n_shape + n_p
        f = [x[base + offs[i] : base + offs[i] + n_cells[i]] for i in range(n_p)]
        a = [x[base + offs[i] + n_cells[i] : base + offs[i + 1]] for i in range(n_p)]
        return shape, th0, f, a

    def model(x: np.ndarray) -> list[np.ndarray]:
        shape, th0, f, a = unpack(x)
        out = []
        for i, p in enumerate(persons):
            g = pattern(p.theta - th0[i], _effective_shape(kind, shape[i], p))
            out.append(DB * np.log(10.0 ** (f[i] / 10.0) + 10.0 ** (a[i] / 10.0) * g[:, None]))
        return out

    def resid(x: np.ndarray) -> np.ndarray:
        return np.concatenate([(m - y)[k] for m, y, k in zip(model(x), data, masks, strict=True)])

    # sparsity: residual of person i, cell j depends on shape(i), theta0(i), f_ij, a_ij
    rows_idx, cols_idx = [], []
    r = 0
    base = n_shape + n_p
    for i in range(n_p):
        rr, cc = np.nonzero(masks[i])
        order = np.lexsort((cc, rr))  # matches boolean-mask flattening (row-major)
        rr, cc = rr[order], cc[order]
        idx = r + np.arange(len(rr))
        deps = []
        if n_shape == 1:
            deps.append(np.zeros_like(cc))
        elif n_shape > 1:
            deps.append(np.full_like(cc, i))
        deps.append(np.full_like(cc, n_shape + i))
        deps.append(base + offs[i] + cc)
        deps.append(base + offs[i] + n_cells[i] + cc)
        for d in deps:
            rows_idx.append(idx)
            cols_idx.append(d)
        r += len(rr)
    n_res = r
    sp = sparse.coo_matrix(
        (
            np.ones(sum(len(v) for v in rows_idx)),
            (np.concatenate(rows_idx), np.concatenate(cols_idx)),
        ),
        shape=(n_res, n_par),
    ).tocsr()

    # start values
    if start is not None:
        x0 = _pack(start, shared=shared, n_p=n_p, n_shape=n_shape)
    else:
        init_shape = {"gauss": 30.0, "gauss_extent": 30.0, "cosq": 20.0}[kind]
        x0_parts: list[np.ndarray] = []
        if n_shape:
            x0_parts.append(np.full(n_shape, init_shape))
        x0_parts.append(np.array([p.angle_deg for p in persons], dtype=np.float64))
        for p, y in zip(persons, data, strict=True):
            far = np.abs(p.theta - p.angle_deg) > 30.0
            near = np.abs(p.theta - p.angle_deg) < 10.0
            f0 = np.nanmedian(np.where(far[:, None], y, np.nan), axis=0)
            pk = np.nanmedian(np.where(near[:, None], y, np.nan), axis=0)
            a0 = DB * np.log(np.maximum(10.0 ** (pk / 10.0) - 10.0 ** (f0 / 10.0), 1e-3))
            x0_parts += [np.nan_to_num(f0, nan=48.0), np.nan_to_num(a0, nan=45.0)]
        x0 = np.concatenate(x0_parts)
    lo = np.full(n_par, -np.inf)
    hi = np.full(n_par, np.inf)
    if n_shape:
        lo[:n_shape], hi[:n_shape] = (2.0, 170.0) if kind != "cosq" else (0.3, 5000.0)
    for i, p in enumerate(persons):
        lo[n_shape + i], hi[n_shape + i] = p.angle_deg - 25.0, p.angle_deg + 25.0
    lo[base:], hi[base:] = 20.0, 80.0
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    sol = least_squares(resid, x0, bounds=(lo, hi), jac_sparsity=sp, x_scale="jac")
    shape, th0, f, a = unpack(sol.x)
    fitted = model(sol.x)
    res = [np.where(k, m - y, np.nan) for m, y, k in zip(fitted, data, masks, strict=True)]
    if fixed_shape is not None:
        shape_out = np.array([fixed_shape])
    else:
        shape_out = shape[:1] if shared else shape
    return Fit(
        shape=shape_out,
        theta0=th0,
        f_db=f,
        a_db=a,
        rss=float(np.sum(sol.fun**2)),
        n=n_res,
        residuals=res,
        fitted=fitted,
    )


def _pack(fit: Fit, *, shared: bool, n_p: int, n_shape: int) -> np.ndarray:
    parts: list[np.ndarray] = []
    if n_shape == 1:
        parts.append(np.array([float(np.mean(fit.shape))]))
    elif n_shape > 1:
        parts.append(np.resize(fit.shape, n_p))
    parts.append(fit.theta0)
    for f, a in zip(fit.f_db, fit.a_db, strict=True):
        parts += [f, a]
    return np.concatenate(parts)


# --------------------------------------------------------------------------------------------
# uncertainty


def block_bootstrap(
    persons: Sequence[Person],
    best: Fit,
    *,
    kind: str,
    shared: bool,
    n_boot: int,
    block_rows: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Moving-block residual bootstrap over angle rows; returns the shape parameter(s) per draw.

    Each replicate adds to the fitted profiles residuals taken in blocks of ``block_rows``
    consecutive angle rows (circularly within each person's window), keeping every range cell
    of a row together: this keeps the strong correlation across range cells and the short-range
    correlation along angle that a pixel-wise bootstrap would destroy.
    """
    draws = []
    for _ in range(n_boot):
        ys = []
        for res, fit_y in zip(best.residuals, best.fitted, strict=True):
            n = res.shape[0]
            n_blocks = -(-n // block_rows)
            starts = rng.integers(0, n, size=n_blocks)
            idx = (starts[:, None] + np.arange(block_rows)[None, :]).reshape(-1)[:n] % n
            ys.append(fit_y + res[idx])
        draws.append(fit_model(persons, kind=kind, shared=shared, ys=ys, start=best).shape)
    return np.asarray(draws)


def profile_curve(
    persons: Sequence[Person], best: Fit, grid: np.ndarray, *, kind: str = "gauss"
) -> np.ndarray:
    """Residual sum of squares with the shared shape parameter held at each grid value."""
    return np.array(
        [fit_model(persons, kind=kind, fixed_shape=float(v), start=best).rss for v in grid]
    )


def profile_interval(grid: np.ndarray, rss: np.ndarray, n: int, *, inflate: float = 1.0) -> list:
    """95 % interval where ``n log(RSS/RSS_min) / inflate <= 3.84`` (Gaussian, iid / n_eff)."""
    stat = n * np.log(rss / rss.min()) / inflate
    inside = np.flatnonzero(stat <= 3.841)
    if inside.size == 0:
        return [float("nan"), float("nan")]
    i0, i1 = int(inside[0]), int(inside[-1])

    def cross(a: int, b: int) -> float:
        if a < 0 or b >= len(grid) or b < 0 or a >= len(grid):
            return float("nan")
        sa, sb = stat[a] - 3.841, stat[b] - 3.841
        return float(grid[a] + (grid[b] - grid[a]) * sa / (sa - sb))

    return [cross(i0 - 1, i0), cross(i1, i1 + 1)]


def residual_correlation_factor(fit: Fit, max_lag: int = 30) -> float:
    """Variance inflation ``1 + 2 sum rho`` of the residuals along angle, times cells per row.

    Residuals are averaged over the cells of each row first; the factor (rows effectively
    counted once per correlated run, cells effectively one) turns the iid profile likelihood
    into a rough effective-sample-size one.
    """
    factors = []
    for res in fit.residuals:
        ok = np.isfinite(res).any(axis=1)
        m = np.nanmean(res[ok], axis=1)
        m = m - m.mean()
        rho = [np.corrcoef(m[:-k], m[k:])[0, 1] for k in range(1, max_lag)]
        s = 0.0
        for v in rho:
            if v <= 0.0:
                break
            s += v
        factors.append((1.0 + 2.0 * s) * res.shape[1])
    return float(np.mean(factors))


def direct_width(person: Person, fit: Fit, index: int, *, bin_deg: float = 1.0) -> float:
    """Full width where the normalised two-way pattern crosses 1/4 (G = 1/2), no shape model.

    ``(10^(y/10) - F^2) / A^2`` (F, A from ``fit``) estimates ``G^2`` pixel by pixel; its median
    in ``bin_deg`` bins of angle off the fitted centre is searched outward from the centre for
    the first bin below 1/4 on each side, with linear interpolation between bins.
    """
    fpow = 10 ** (fit.f_db[index] / 10.0)
    apow = 10 ** (fit.a_db[index] / 10.0)
    g2 = (10 ** (person.y / 10.0) - fpow[None, :]) / apow[None, :]
    delta = np.repeat((person.theta - fit.theta0[index])[:, None], g2.shape[1], axis=1)
    ok = np.isfinite(g2)
    edges = np.arange(-HALF_WINDOW_DEG, HALF_WINDOW_DEG + bin_deg, bin_deg)
    centres = 0.5 * (edges[:-1] + edges[1:])
    which = np.digitize(delta[ok], edges) - 1
    med = np.array(
        [
            np.median(g2[ok][which == k]) if np.any(which == k) else np.nan
            for k in range(len(centres))
        ]
    )
    mid = int(np.argmin(np.abs(centres)))
    half = []
    for step in (1, -1):
        k = mid
        while 0 <= k + step < len(centres) and not (med[k + step] < 0.25):
            k += step
        if not 0 <= k + step < len(centres):
            return float("nan")
        a, b = med[k], med[k + step]
        half.append(abs(centres[k] + step * bin_deg * (a - 0.25) / (a - b)))
    return float(sum(half))


# --------------------------------------------------------------------------------------------
# plot


def make_plot(
    persons: Sequence[Person], gauss: Fit, cosq: Fit, per_person: Sequence[dict], path: Path
) -> None:
    """Profiles (every cell, thin) with the shared Gaussian and cos^q fits, one panel each."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 7.5), layout="constrained")
    axes = fig.subplots(2, 3)
    panels = [axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]]
    hp = float(gauss.shape[0])
    q = float(cosq.shape[0])
    for i, (p, ax) in enumerate(zip(persons, panels, strict=True)):
        cmap = fig_io.colormap_table("viridis", n=max(p.y.shape[1], 2))
        th = np.linspace(p.theta.min(), p.theta.max(), 400)
        for j in range(p.y.shape[1]):
            ax.plot(p.theta, p.y[:, j], ".", ms=1.5, color=cmap[j], alpha=0.6)
            fg, ag = gauss.f_db[i][j], gauss.a_db[i][j]
            ax.plot(
                th,
                DB * np.log(10 ** (fg / 10) + 10 ** (ag / 10) * g_gauss(th - gauss.theta0[i], hp)),
                "-",
                color=cmap[j],
                lw=0.9,
            )
        j = int(np.argmax(gauss.a_db[i] - gauss.f_db[i]))
        fc, ac = cosq.f_db[i][j], cosq.a_db[i][j]
        ax.plot(
            th,
            DB * np.log(10 ** (fc / 10) + 10 ** (ac / 10) * g_cosq(th - cosq.theta0[i], q)),
            "--",
            color="tab:red",
            lw=1.2,
            label=f"cos^q, q={q:.1f} (strongest cell)",
        )
        pp = per_person[i]
        ax.set_title(
            f"person at ({p.range_m:g} m, {p.angle_deg:g} deg): own hpbw {pp['hpbw_deg']:.1f} deg",
            fontsize=9,
        )
        ax.set_xlabel("angle (deg)")
        ax.set_ylabel("map value (dB)")
        ax.legend(fontsize=7, loc="lower center")
    # normalised beam: per-pixel estimate of the two-way power pattern
    ax = axes[0, 2]
    dd = np.linspace(-HALF_WINDOW_DEG, HALF_WINDOW_DEG, 400)
    for i, p in enumerate(persons):
        fpow = 10 ** (gauss.f_db[i] / 10)
        apow = 10 ** (gauss.a_db[i] / 10)
        best = np.argsort(gauss.a_db[i] - gauss.f_db[i])[-3:]
        lin = (10 ** (p.y[:, best] / 10) - fpow[best]) / apow[best]
        ax.plot(
            np.repeat((p.theta - gauss.theta0[i])[:, None], len(best), axis=1).ravel(),
            lin.ravel(),
            ".",
            ms=1.5,
            alpha=0.5,
            label=f"{p.range_m:g} m",
        )
    ax.plot(dd, g_gauss(dd, hp), "k-", lw=1.5, label=f"Gaussian, hpbw {hp:.1f} deg")
    ax.plot(dd, g_cosq(dd, q), "r--", lw=1.2, label=f"cos^q, q {q:.1f}")
    ax.axhline(0.25, color="grey", lw=0.6, ls=":")
    ax.set_ylim(-0.6, 1.6)
    ax.set_xlabel("angle off the fitted centre (deg)")
    ax.set_ylabel("(|m|^2 - F^2) / A^2  (= G^2)")
    ax.set_title("normalised two-way pattern (3 strongest cells each)", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[1, 2]
    for i, p in enumerate(persons):
        ax.hist(
            gauss.residuals[i][np.isfinite(gauss.residuals[i])],
            bins=60,
            histtype="step",
            label=f"{p.range_m:g} m",
        )
    ax.set_xlabel("residual, shared Gaussian fit (dB)")
    ax.set_title(f"residual RMS {gauss.rms:.2f} dB", fontsize=9)
    ax.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    _write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------------------------


def run(
    *,
    data: Path,
    out_json: Path,
    out_png: Path | None,
    n_boot: int = 200,
    block_rows: int = 10,
    seed: int = 20210,
) -> dict[str, Any]:
    """Do the whole fit; returns the JSON document it writes."""
    path = data / IMAGE
    rgb = fig_io.read_image(path)
    cal = calibrate(rgb)
    ds = fig_io.read_figure(
        path,
        range_extent=tuple(cal["range_extent"]),
        angle_extent=tuple(cal["angle_extent"]),
        value_range=tuple(cal["value_range"]),
        max_color_distance=MAX_COLOR_DISTANCE,
    )
    values = ds["intensity"].values[0]
    angle = ds["angle_deg"].values
    rng_m = ds["range_m"].values
    persons = [extract_person(values, angle, rng_m, cal["value_range"], t) for t in PERSONS]

    gauss = fit_model(persons, kind="gauss")
    own = fit_model(persons, kind="gauss", shared=False, start=gauss)
    ext = fit_model(persons, kind="gauss_extent", start=gauss)
    cosq = fit_model(persons, kind="cosq")
    gen = np.random.default_rng(seed)
    boot = block_bootstrap(
        persons, gauss, kind="gauss", shared=True, n_boot=n_boot, block_rows=block_rows, rng=gen
    )[:, 0]
    boot_own = block_bootstrap(
        persons, own, kind="gauss", shared=False, n_boot=n_boot, block_rows=block_rows, rng=gen
    )
    boot_q = block_bootstrap(
        persons, cosq, kind="cosq", shared=True, n_boot=n_boot, block_rows=block_rows, rng=gen
    )[:, 0]
    hp = float(gauss.shape[0])
    ci = [float(v) for v in np.percentile(boot, [2.5, 97.5])]
    grid = np.linspace(max(hp - 12.0, 5.0), hp + 12.0, 49)
    prof = profile_curve(persons, gauss, grid)
    naive = profile_interval(grid, prof, gauss.n)
    inflate = residual_correlation_factor(gauss)
    neff_ci = profile_interval(grid, prof, gauss.n, inflate=inflate)
    own_vals = np.asarray(own.shape, dtype=np.float64)
    t975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571}[len(own_vals) - 1]
    between = own_vals.std(ddof=1) / math.sqrt(len(own_vals))
    per_person = []
    for i, p in enumerate(persons):
        res = own.residuals[i]
        contrast = own.a_db[i] - own.f_db[i]
        per_person.append(
            {
                "range_m": p.range_m,
                "angle_deg": p.angle_deg,
                "theta0_deg": round(float(own.theta0[i]), 2),
                "hpbw_deg": round(float(own_vals[i]), 2),
                "ci95_deg": [
                    round(float(v), 2) for v in np.percentile(boot_own[:, i], [2.5, 97.5])
                ],
                "peak_over_floor_db": round(
                    float(np.max(DB * np.log1p(10 ** (contrast / 10.0)))), 2
                ),
                "rms_db": round(float(np.sqrt(np.nanmean(res**2))), 3),
                "n_cells": int(p.y.shape[1]),
                "cells_range_m": [round(float(v), 2) for v in (p.cell_range_m[[0, -1]])],
                "n_pixels": int(np.isfinite(p.y).sum()),
                "censored_pixels": p.censored,
                "person_angular_width_deg": round(p.width_deg, 2),
            }
        )
    q = float(cosq.shape[0])
    q_ci = [float(v) for v in np.percentile(boot_q, [2.5, 97.5])]

    direct = [direct_width(p, gauss, i) for i, p in enumerate(persons)]
    truth = np.array([p.angle_deg for p in persons])
    axis_slope, axis_offset = np.polyfit(truth, gauss.theta0, 1)

    # sensitivity of the shared hpbw to the analysis choices
    sens: dict[str, Any] = {}
    variants: list[tuple[str, dict[str, Any]]] = [
        ("half_window_40deg", {"half_window_deg": 40.0}),
        ("half_window_60deg", {"half_window_deg": 60.0}),
        ("cell_2_columns", {"cell_cols": 2}),
        ("cell_8_columns", {"cell_cols": 8}),
    ]
    for label, kw in variants:
        ps = [extract_person(values, angle, rng_m, cal["value_range"], t, **kw) for t in PERSONS]
        sens[label] = round(float(fit_model(ps, kind="gauss").shape[0]), 2)
    loose = fig_io.read_figure(
        path,
        range_extent=tuple(cal["range_extent"]),
        angle_extent=tuple(cal["angle_extent"]),
        value_range=tuple(cal["value_range"]),
    )["intensity"].values[0]
    ps = [extract_person(loose, angle, rng_m, cal["value_range"], t) for t in PERSONS]
    sens["max_color_distance_0.15"] = round(float(fit_model(ps, kind="gauss").shape[0]), 2)
    for blk in (5, 20):
        b = block_bootstrap(
            persons,
            gauss,
            kind="gauss",
            shared=True,
            n_boot=max(n_boot // 2, 10),
            block_rows=blk,
            rng=gen,
        )[:, 0]
        sens[f"bootstrap_ci95_block_{blk}_rows"] = [
            round(float(v), 2) for v in np.percentile(b, [2.5, 97.5])
        ]
    doc: dict[str, Any] = {
        "hpbw_deg": round(hp, 2),
        "ci95_deg": [round(v, 2) for v in ci],
        "bootstrap_median_deg": round(float(np.median(boot)), 2),
        "method": (
            "Gaussian one-way power pattern, magnitude-dB map modelled per range cell as "
            "10log10(F^2 + A^2 G(theta-theta0)^2), F and A per range cell "
            f"({CELL_COLS} image columns, ~0.17 m), theta0 per person, hpbw shared; least "
            f"squares on dB over +-{HALF_WINDOW_DEG:g} deg; CI: moving-block residual bootstrap "
            f"over angle rows (blocks of {block_rows} rows ~{block_rows * 0.42:.1f} deg, all "
            f"cells of a row together), {n_boot} replicates, percentile interval"
        ),
        "per_person": per_person,
        "cosq_q": round(q, 2),
        "cosq_q_ci95": [round(v, 2) for v in q_ci],
        "cosq_hpbw_deg": round(cosq_hpbw(q), 2),
        "residual_rms_db": round(gauss.rms, 3),
        "cosq_residual_rms_db": round(cosq.rms, 3),
        "per_person_model_residual_rms_db": round(own.rms, 3),
        "between_person": {
            "mean_hpbw_deg": round(float(own_vals.mean()), 2),
            "sd_deg": round(float(own_vals.std(ddof=1)), 2),
            "t_ci95_deg": [
                round(float(own_vals.mean() - t975 * between), 2),
                round(float(own_vals.mean() + t975 * between), 2),
            ],
        },
        "extent_corrected_hpbw_deg": round(float(ext.shape[0]), 2),
        "person_width_m": PERSON_WIDTH_M,
        "profile_likelihood_ci95_deg": {
            "iid": [round(v, 2) for v in naive],
            "effective_n": [round(v, 2) for v in neff_ci],
            "variance_inflation": round(inflate, 1),
        },
        "direct_minus6db_width_deg": {
            "per_person": [round(v, 2) for v in direct],
            "mean": round(float(np.mean(direct)), 2),
        },
        "angle_axis_check": {
            "theta0_minus_truth_deg": [round(float(v), 2) for v in gauss.theta0 - truth],
            "slope_fitted_vs_truth": round(float(axis_slope), 4),
            "offset_deg": round(float(axis_offset), 2),
        },
        "sensitivity_hpbw_deg": sens,
        "n_pixels": gauss.n,
        "censored_pixels": int(sum(p.censored for p in persons)),
        "axes": {
            k: cal[k]
            for k in ("plot_box", "colorbar_box", "range_extent", "angle_extent", "value_range")
        }
        | {"ticks": cal["ticks"]},
        "source": SOURCE,
    }
    doc = json.loads(json.dumps(doc, default=float))
    payload = (json.dumps(doc, indent=2, sort_keys=False) + "\n").encode()
    _write_bytes(out_json, payload)
    if out_png is not None:
        make_plot(persons, gauss, cosq, per_person, out_png)
    return doc


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(prog="python -m experiments.beam_fit", description=__doc__)
    ap.add_argument("--data", type=Path, default=None, help="data root (default $ROTSIM_DATA)")
    ap.add_argument("--out-json", type=Path, default=REPO / "rotsim" / "data" / "beam_fit.json")
    ap.add_argument("--out-png", type=Path, default=REPO / "docs" / "beam_fit.png")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--n-boot", type=int, default=200)
    ap.add_argument("--block-rows", type=int, default=10)
    ap.add_argument("--seed", type=int, default=20210)
    args = ap.parse_args(argv)
    data = args.data if args.data is not None else data_root()
    if not (data / IMAGE).is_file():
        print(
            f"error: {data / IMAGE} not found; set ROTSIM_DATA to the shared data folder",
            file=sys.stderr,
        )
        return 2
    doc = run(
        data=data,
        out_json=args.out_json,
        out_png=None if args.no_plot else args.out_png,
        n_boot=args.n_boot,
        block_rows=args.block_rows,
        seed=args.seed,
    )
    print(
        json.dumps(
            {k: doc[k] for k in ("hpbw_deg", "ci95_deg", "cosq_q", "residual_rms_db")}
            | {"per_person": [(p["hpbw_deg"], p["ci95_deg"]) for p in doc["per_person"]]}
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
