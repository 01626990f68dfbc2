"""Gradient-based refinement: fit the expected map (:mod:`rotsim.expected`) to a measured map.

The morphological estimator and CFAR give each target to within a bin or two and several
degrees. :func:`fit_map` refines range, angle and amplitude of all of them by weighted least
squares of the map against the physics model, with optimistix's Levenberg-Marquardt.

Why Levenberg-Marquardt and not Gauss-Newton: the misfit is far from quadratic a bin away from
the optimum (the rectangular window's transform has side lobes, the Rice mean saturates, the
beam is a Gaussian in angle), so undamped Gauss-Newton steps overshoot from the detectors'
starts; LM's trust region damps those steps and becomes Gauss-Newton near the optimum, where its
``J^T J`` gives the covariance.

What is fitted, for every target: slant range from the antenna (m), azimuth (deg), RCS (dBsm,
the amplitude through the radar equation) and the log of the noise floor of its window; for the
map: a model-mismatch variance, by moments. Every target is fitted in its own *window* of the
map (``2 window_m`` in range by ``2 window_deg`` in angle about its start, shifted inside the map
at the edges) with all other targets in the model; the residuals ``(data - mean) / sqrt(var +
mismatch)`` use the model's own variance (the Rice variance of the chirp mean, divided by the
receivers averaged), held at the previous pass's estimate so the weights do not move the optimum.

The steps:

1. starts: the detections (default: the union of :func:`estimators.morph.detect_map` and
   :func:`estimators.cfar.detect_cfar`, merged within a bin and a degree), read off the map's
   own axes and converted to physical range and angle (:func:`rotsim.expected.physical_axes`),
   those within a bin and 2 deg of an earlier one merged into it (two starts on one target,
   each solved with the other held, both wander off it);
   the RCS from a grid of trial values, the floor from the window's median;
2. multi-start: without a window (``reference`` and ``magnitude`` maps) the misfit has false
   minima a fraction of a bin away, so every target is evaluated alone on a grid of range
   offsets (+-2 bins, 1/8-bin steps) and RCS values, solved from the ``starts`` best grid
   points (vmapped, each target with its neighbours held) and keeps the best solve;
3. the mismatch variance by moments (mean squared residual less the model variance), the
   weights recomputed, and every target refitted from its best start;
4. pruning: of two that converge to the same place (within a bin and 2 deg) the stronger (RCS)
   stays; then, with those duplicates gone, a target whose removal raises its window's
   chi-square by less than ``min_delta_chi2`` is a false start and is dropped;
5. the survivors re-windowed about their fits, the mismatch and weights recomputed, and every
   target fitted once more with its neighbours at their new values: each target's optimistix
   result code, steps, chi-square per degree of freedom and Gauss-Newton covariance
   ``(J^T J)^-1`` come from this solve;
6. the covariance scaled by the window's residual correlation area (:func:`correlation_area`):
   the weights whiten each pixel, but the model mismatch (clutter, a person's several
   scatterers, a car's extent) is structured, spread over a target's response, so neighbouring
   residuals are alike and ``A`` correlated pixels carry the information of about one; without
   the scaling the posterior's 90% intervals of the Table 2 scenes held 24% of the ranges.
   On a map of the model plus its own noise the residuals are white and ``A`` is about 1.

All targets are fitted at once in the sense that every window's model holds every target near
it, but the solves are block-coordinate (each target's four parameters with its neighbours held,
two passes), not one Levenberg-Marquardt over all parameters: that joint solve, tried first,
took 153 s per Table 2 case (21 targets, a 52,000 x 84 Jacobian per step) on 2 cores, against
a few seconds for the vmapped blocks. Where windows overlap strongly the blocks' covariances
leave out the targets' cross-correlation.

A fit is reported as poor (``fit_ok`` False in the table) when its result code is not
``successful``, its window's chi-square per degree of freedom exceeds ``max_chi2_dof``, or the
target left its window; the numbers are still returned, never silently replaced.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pandas as pd
import xarray as xr

from rotsim import config as cfgmod
from rotsim import expected
from rotsim.dataset import check_map
from rotsim.signal import Radar

__all__ = [
    "FIT_COLUMNS",
    "RESULT_NAMES",
    "FitSolution",
    "correlation_area",
    "fit_map",
    "initial_detections",
    "map_data",
    "map_radar",
]

# optimistix's result codes, in its order (the integer written to the table)
RESULT_NAMES = tuple(optx.RESULTS._name_to_item)
FIT_COLUMNS = [
    "range_m",
    "angle_deg",
    "rcs_dbsm",
    "range_sd",
    "angle_sd",
    "rcs_sd",
    "chi2_dof",
    "delta_chi2",
    "corr_area",
    "result",
    "result_name",
    "steps",
    "fit_ok",
]
# what the fit and the posterior add to a detection table: SDs and 90% intervals
INTERVAL_COLUMNS = ["range_sd", "angle_sd", "range_lo", "range_hi", "angle_lo", "angle_hi"]
DEAD_RCS_DB = -200.0  # padding targets: no power to speak of
PARAMS = 4  # range, angle, rcs, log floor
GRID_BINS = 2  # the start grid spans +-2 range bins in steps of 1/8 bin
NEIGHBOURS = 8  # targets summed in each window's model: its own and the 7 nearest


def map_radar(ds: xr.Dataset, radar: Radar | None = None) -> Radar:
    """The radar a map was made with: its stored configuration, default beam, leakage, noise."""
    if radar is not None:
        return radar
    try:
        stored = json.loads(ds.attrs["config"])["radar"]
    except (KeyError, TypeError, json.JSONDecodeError) as err:
        raise ValueError(
            "the map carries no radar configuration (attrs['config']['radar']): pass radar="
        ) from err
    return Radar(config=cfgmod.from_dict(stored))


def map_data(ds: xr.Dataset) -> tuple[np.ndarray, int]:
    """The receivers' mean map in the mode's linear quantity (angle, range), and their count."""
    check_map(ds, "ds")
    values = np.asarray(ds["intensity"].values, dtype=np.float64)
    if int(ds.attrs["db"]):
        factor = 10.0 if ds.attrs["quantity"] == "power" else 20.0
        values = 10.0 ** (values / factor)  # -inf dB (blanked bins) -> 0
    if not np.all(np.isfinite(values)):
        raise ValueError(f"ds.intensity has {int(np.sum(~np.isfinite(values)))} non-finite values")
    return values.mean(axis=0), values.shape[0]


def initial_detections(ds: xr.Dataset) -> pd.DataFrame:
    """Union of the morphological and CFAR detections, merged within a bin and a degree."""
    from estimators.cfar import detect_cfar
    from estimators.morph import detect_map

    parts = [detect_map(ds)[["range_m", "angle_deg"]], detect_cfar(ds)[["range_m", "angle_deg"]]]
    det = pd.concat(parts, ignore_index=True).to_numpy(dtype=float).reshape(-1, 2)
    dr = float(np.median(np.diff(ds["range_m"].values)))
    keep: list[np.ndarray] = []
    for d in det:
        if not any(abs(d[0] - k[0]) <= dr and abs(d[1] - k[1]) <= 1.0 for k in keep):
            keep.append(d)
    return pd.DataFrame(np.array(keep).reshape(-1, 2), columns=["range_m", "angle_deg"])


@dataclass(frozen=True)
class Windows:
    """Each target's window: frame and bin indices (fixed size), and the map there."""

    frames: np.ndarray  # (T, F)
    bins: np.ndarray  # (T, B)
    data: np.ndarray  # (T, F, B)


def _windows(data: np.ndarray, f0: np.ndarray, b0: np.ndarray, hf: int, hb: int) -> Windows:
    n_f, n_b = data.shape
    nf, nb = min(2 * hf + 1, n_f), min(2 * hb + 1, n_b)
    fs = np.clip(np.round(f0).astype(int) - hf, 0, n_f - nf)
    bs = np.clip(np.round(b0).astype(int) - hb, 0, n_b - nb)
    frames = fs[:, None] + np.arange(nf)[None, :]
    bins = bs[:, None] + np.arange(nb)[None, :]
    return Windows(frames, bins, data[frames[:, :, None], bins[:, None, :]])


def _targets(theta: jax.Array) -> expected.MapTargets:
    return expected.MapTargets(range_m=theta[:, 0], angle_deg=theta[:, 1], rcs_dbsm=theta[:, 2])


class _Problem(eqx.Module):
    """The pieces of the misfit that do not change during a solve."""

    radar: Radar
    mode: str = eqx.field(static=True)
    window_name: str = eqx.field(static=True)
    rx: int = eqx.field(static=True)

    def window_model(self, theta, log_floor, frames, bins, nb):
        """Model mean and variance of the receivers' mean map in one window, from the targets
        ``nb`` (the window's own target and its nearest neighbours)."""
        return self.from_power(self.window_power(theta[nb], frames, bins), log_floor, bins)

    def window_power(self, theta, frames, bins, leakage=True):
        """Signal power of targets ``theta`` (rows of range, angle, RCS) in one window."""
        return expected.signal_power(
            self.radar,
            _targets(theta),
            mode=self.mode,
            window_name=self.window_name,
            frames=frames,
            bins=bins,
            leakage=leakage,
        )

    def from_power(self, power, log_floor, bins):
        """Mean and variance of the receivers' mean map from a window's signal power."""
        m = expected.map_from_power(
            self.radar,
            power,
            mode=self.mode,
            window_name=self.window_name,
            floor_scale=jnp.exp(log_floor),
            bins=bins,
        )
        return m.mean, m.variance / self.rx

    def residuals(self, free, args):
        """Weighted residuals of target ``t``'s window with only its parameters free."""
        theta, t, frames, bins, nb, data, weight = args
        th = theta.at[t, :3].set(free[:3])
        mean, _ = self.window_model(th, free[3], frames, bins, nb)
        return ((data - mean) * weight).ravel()

    def weights(self, theta, log_floor, frames, bins, nb, mismatch):
        _, var = self.window_model(theta, log_floor, frames, bins, nb)
        live = var > 0
        return jnp.where(live, 1.0 / jnp.sqrt(jnp.where(live, var, 1.0) + mismatch), 0.0)


def _solver(rtol: float, atol: float) -> optx.LevenbergMarquardt:
    return optx.LevenbergMarquardt(rtol=rtol, atol=atol)


@eqx.filter_jit
def _local_fits(
    problem, theta, log_floor, starts, win_f, win_b, win_n, data, weight, max_steps, tol
):
    """Fit every (target, start) pair in its own window, neighbours held: vmapped LM."""
    solver = _solver(*tol)

    def one(t, start):
        args = (theta, t, win_f[t], win_b[t], win_n[t], data[t], weight[t])
        sol = optx.least_squares(
            problem.residuals, solver, start, args=args, max_steps=max_steps, throw=False
        )
        r = problem.residuals(sol.value, args)
        return sol.value, jnp.sum(r * r), sol.result._value, sol.stats["num_steps"]

    t_idx = jnp.arange(theta.shape[0])
    return jax.vmap(lambda s: jax.vmap(one)(t_idx, s), in_axes=1, out_axes=1)(starts)


@eqx.filter_jit
def _chi2_without(problem, theta, log_floor, win_f, win_b, win_n, data, weight):
    """Each window's chi-square with its target, and with its target removed."""

    def one(t):
        mean, _ = problem.window_model(theta, log_floor[t], win_f[t], win_b[t], win_n[t])
        gone = theta.at[t, 2].set(DEAD_RCS_DB)
        mean0, _ = problem.window_model(gone, log_floor[t], win_f[t], win_b[t], win_n[t])
        with_t = jnp.sum(((data[t] - mean) * weight[t]) ** 2)
        without = jnp.sum(((data[t] - mean0) * weight[t]) ** 2)
        return with_t, without

    return jax.vmap(one)(jnp.arange(theta.shape[0]))


@eqx.filter_jit
def _all_weights(problem, theta, log_floor, win_f, win_b, win_n, mismatch):
    mismatch = jnp.broadcast_to(mismatch, (theta.shape[0],))
    return jax.vmap(
        lambda t: problem.weights(theta, log_floor[t], win_f[t], win_b[t], win_n[t], mismatch[t])
    )(jnp.arange(theta.shape[0]))


@eqx.filter_jit
def _raw_moments(problem, theta, log_floor, win_f, win_b, win_n, data):
    """Per window: sum of (data - mean)^2 - var over live pixels, and their count."""

    def one(t):
        mean, var = problem.window_model(theta, log_floor[t], win_f[t], win_b[t], win_n[t])
        live = var > 0
        return jnp.sum(jnp.where(live, (data[t] - mean) ** 2 - var, 0.0)), jnp.sum(live)

    return jax.vmap(one)(jnp.arange(theta.shape[0]))


@eqx.filter_jit
def _local_jtj(problem, theta, log_floor, value, win_f, win_b, win_n, data, weight):
    """Gauss-Newton ``J^T J`` of each target's four parameters in its window."""

    def one(t):
        args = (theta, t, win_f[t], win_b[t], win_n[t], data[t], weight[t])
        jac = jax.jacfwd(problem.residuals)(value[t], args)
        return jac.T @ jac

    return jax.vmap(one)(jnp.arange(theta.shape[0]))


@eqx.filter_jit
def _residual_maps(problem, theta, log_floor, win_f, win_b, win_n, data, weight):
    """Each window's weighted residuals ``(data - mean) * weight`` (frames, bins)."""

    def one(t):
        mean, _ = problem.window_model(theta, log_floor[t], win_f[t], win_b[t], win_n[t])
        return (data[t] - mean) * weight[t]

    return jax.vmap(one)(jnp.arange(theta.shape[0]))


def correlation_length(resid: np.ndarray, axis: int) -> float:
    """Integrated autocorrelation length (pixels, at least 1) of ``resid`` along ``axis``.

    ``1 + 2 sum_k rho_k`` over lags 1, 2, ... up to the first non-positive correlation (the
    initial-positive-sequence truncation: past it the estimates are noise); NaN pixels are
    left out. White residuals give about 1.
    """
    x = np.moveaxis(np.asarray(resid, dtype=float), axis, -1)
    ok = np.isfinite(x)
    if ok.sum() < 2:
        return 1.0
    x = np.where(ok, x - x[ok].mean(), 0.0)  # missing pixels add nothing to the sums below
    var = float(np.sum(x * x) / ok.sum())
    if not var > 0:
        return 1.0
    total = 1.0
    for lag in range(1, x.shape[-1] // 2):
        pairs = int(np.sum(ok[..., lag:] & ok[..., :-lag]))
        if pairs == 0:
            break
        rho = float(np.sum(x[..., lag:] * x[..., :-lag])) / pairs / var
        if rho <= 0:
            break
        total += 2.0 * rho
    return float(total)


def correlation_area(resid: np.ndarray) -> float:
    """Correlation area (pixels, at least 1) of a 2-D residual map: the product of its two
    axes' :func:`correlation_length`, the number of pixels that make one independent sample.

    Examples
    --------
    >>> import numpy as np
    >>> white = np.random.default_rng(0).normal(size=(200, 200))
    >>> round(correlation_area(white), 1)
    1.0
    >>> smooth = np.repeat(np.repeat(white, 3, axis=0), 2, axis=1)  # blocks of 3 x 2 pixels
    >>> round(correlation_area(smooth))  # lengths 1 + 2(2/3 + 1/3) = 3 and 1 + 2(1/2) = 2
    6
    """
    if np.ndim(resid) != 2:
        raise ValueError(f"resid has shape {np.shape(resid)}, expected a 2-D map")
    return correlation_length(resid, 0) * correlation_length(resid, 1)


@dataclass
class FitSolution:
    """The fitted targets and how well the fit went.

    ``range_m`` is the slant range from the antenna and ``angle_deg`` the azimuth from the
    rotor axis, both physical (not the authors' axis labels); ``covariance`` is each target's
    Gauss-Newton covariance of (range, angle, rcs, log floor) in its window; ``result`` and
    ``steps`` the optimistix result code (names in :data:`RESULT_NAMES`) and step count of each
    target's final solve; ``mismatch_var`` each window's model-mismatch variance;
    ``corr_area`` each window's residual correlation area in pixels (the covariance is already
    scaled by it).
    """

    range_m: np.ndarray
    angle_deg: np.ndarray
    rcs_dbsm: np.ndarray
    log_floor: np.ndarray
    covariance: np.ndarray
    chi2_dof: np.ndarray
    delta_chi2: np.ndarray
    result: np.ndarray
    steps: np.ndarray
    chi2_dof_total: float
    mismatch_var: np.ndarray
    fit_ok: np.ndarray
    corr_area: np.ndarray | None = None
    windows: Windows | None = field(default=None, repr=False)
    mode: str = "reference"
    dropped: int = 0
    window_name: str = "hann"

    @property
    def count(self) -> int:
        return int(self.range_m.size)

    @property
    def result_name(self) -> list[str]:
        return [RESULT_NAMES[int(r)] for r in self.result]

    def to_frame(self) -> pd.DataFrame:
        """A row per target with :data:`FIT_COLUMNS`."""
        sd = np.sqrt(np.clip(np.diagonal(self.covariance, axis1=1, axis2=2), 0.0, None))
        return pd.DataFrame(
            {
                "range_m": self.range_m,
                "angle_deg": self.angle_deg,
                "rcs_dbsm": self.rcs_dbsm,
                "range_sd": sd[:, 0],
                "angle_sd": sd[:, 1],
                "rcs_sd": sd[:, 2],
                "chi2_dof": self.chi2_dof,
                "delta_chi2": self.delta_chi2,
                "corr_area": (np.ones(self.count) if self.corr_area is None else self.corr_area),
                "result": self.result,
                "result_name": self.result_name,
                "steps": self.steps,
                "fit_ok": self.fit_ok,
            },
            columns=FIT_COLUMNS,
        )


def _bucket(n: int) -> int:
    return max(4, 1 << max(0, math.ceil(math.log2(max(n, 1)))))


def _pad(theta: np.ndarray, n: int) -> np.ndarray:
    out = np.tile(np.array([[10.0, -1e3, DEAD_RCS_DB]]), (n, 1))
    out[: len(theta)] = theta
    return out


def _check_positive(name: str, value: Any) -> float:
    v = float(value)
    if not v > 0 or not math.isfinite(v):
        raise ValueError(f"{name} is {value!r}, expected a positive number")
    return v


def fit_map(
    ds: xr.Dataset,
    detections: pd.DataFrame | np.ndarray | None = None,
    *,
    radar: Radar | None = None,
    window_m: float = 0.8,
    window_deg: float = 20.0,
    starts: int = 3,
    max_steps: int = 64,
    min_delta_chi2: float = 25.0,
    max_chi2_dof: float = 2.0,
    rtol: float = 1e-4,
    atol: float = 1e-4,
    throw: bool = False,
) -> FitSolution:
    """Refine detections on a map by fitting the expected map to it.

    Parameters
    ----------
    ds : xarray.Dataset
        A map of mode ``reference``, ``magnitude`` or ``calibrated`` (linear or dB); its
        receivers are averaged.
    detections : DataFrame or (n, 2) array, optional
        Starts, ``range_m`` and ``angle_deg`` read off the map's own axes (what
        :mod:`estimators.morph` and :mod:`estimators.cfar` return). Default: their union
        (:func:`initial_detections`).
    radar : Radar, optional
        Beam, leakage and noise of the model (default: the map's stored configuration with the
        default beam, leakage and noise).
    window_m, window_deg : float
        Half-widths of each target's window in range and angle.
    starts : int
        Solves per target, from the best points (at least a quarter bin apart) of a grid of
        range offsets over +-2 bins and RCS values, each target alone; the multi-start solves
        get half of ``max_steps``.
    max_steps : int
        Levenberg-Marquardt steps per target's solve; the joint fit gets four times as many.
    min_delta_chi2 : float
        A target must lower its window's chi-square by this much to stay (25: five sigma).
    max_chi2_dof : float
        Above this chi-square per degree of freedom in its window a target's fit is poor.
    rtol, atol : float
        optimistix tolerances on the step (the maps are float32: an on-bin target's range
        sits in a flat valley where smaller steps are rounding noise).
    throw : bool
        Raise when the joint fit does not succeed (default: report it in ``result``).

    Returns
    -------
    FitSolution

    Examples
    --------
    >>> import jax
    >>> from rotsim import maps, signal
    >>> from rotsim.config import RadarConfig
    >>> from rotsim.targets import PointTarget, scene_scatterers
    >>> cfg = RadarConfig(frames=80, fov_deg=40.0, chirps=16)
    >>> radar = signal.Radar(config=cfg, clutter=signal.no_clutter())
    >>> scat = scene_scatterers([PointTarget(10.05, 20.0, rcs_dbsm=0.0, height_m=1.0)])
    >>> ds = maps.range_angle_map(signal.simulate(radar, scat, jax.random.key(0)), cfg)
    >>> sol = fit_map(ds, [[9.9, 20.5]], radar=radar)
    >>> round(float(sol.range_m[0]), 1), round(float(sol.angle_deg[0]))
    (10.0, 20)
    """
    window_m = _check_positive("window_m", window_m)
    window_deg = _check_positive("window_deg", window_deg)
    if not isinstance(starts, int) or starts < 1:
        raise ValueError(f"starts is {starts!r}, expected an integer >= 1")
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps is {max_steps!r}, expected an integer >= 1")
    mode = str(ds.attrs.get("mode"))
    if mode not in expected.maps.MODES:
        raise ValueError(f"map mode is {mode!r}, expected one of {expected.maps.MODES}")
    radar = map_radar(ds, radar)
    cfg = radar.config
    data, n_rx = map_data(ds)
    label_r, label_a = ds["range_m"].values, ds["angle_deg"].values
    phys_r, phys_a = expected.physical_axes(cfg, mode)
    if data.shape != (phys_a.size, phys_r.size):
        raise ValueError(
            f"the map is {data.shape} (angle, range) but its configuration gives "
            f"{(phys_a.size, phys_r.size)}"
        )
    if detections is None:
        detections = initial_detections(ds)
    det = np.asarray(
        detections[["range_m", "angle_deg"]]
        if isinstance(detections, pd.DataFrame)
        else detections,
        dtype=float,
    ).reshape(-1, 2)
    window = str(json.loads(ds.attrs["config"]).get("window") or "hann")
    problem = _Problem(radar=radar, mode=mode, window_name=window, rx=n_rx)
    empty = FitSolution(
        *(np.zeros(0) for _ in range(4)),
        covariance=np.zeros((0, PARAMS, PARAMS)),
        chi2_dof=np.zeros(0),
        delta_chi2=np.zeros(0),
        result=np.zeros(0, dtype=int),
        steps=np.zeros(0, dtype=int),
        chi2_dof_total=float("nan"),
        mismatch_var=np.zeros(0),
        fit_ok=np.zeros(0, dtype=bool),
        mode=mode,
    )
    if det.shape[0] == 0:
        return empty

    # 1. starts in pixels and in physical units
    b0 = np.interp(det[:, 0], label_r, np.arange(label_r.size))
    f0 = np.interp(det[:, 1], label_a, np.arange(label_a.size))
    dr = float(cfgmod.range_bin(cfg))
    da = float(np.median(np.abs(np.diff(phys_a)))) if phys_a.size > 1 else 1.0
    hb = max(1, int(round(window_m / dr)))
    hf = max(1, int(round(window_deg / da)))
    start = np.stack(
        [
            np.interp(b0, np.arange(phys_r.size), phys_r),
            np.interp(f0, np.arange(phys_a.size), phys_a),
            np.zeros(det.shape[0]),
        ],
        axis=1,
    )
    # starts within a bin and 2 deg of an earlier one are one target (the duplicates rule of
    # step 4): solved side by side, each would see the target explained by the other, held at
    # its start, and wander off to fit noise, and both would be lost
    first = _duplicates(
        np.concatenate([start[:, :2], -np.arange(len(start))[:, None]], axis=1),
        np.ones(len(start), dtype=bool),
        dr,
    )
    merged = int(np.sum(~first))
    start, f0, b0 = start[first], f0[first], b0[first]
    theta, log_floor, win, win_f, win_b, win_n, wdata, real = _prepare(
        problem, data, start, f0, b0, hf, hb, window_m, window_deg, mode
    )
    size = theta.shape[0]
    # RCS from a grid of trial values, each target alone; a start whose best RCS lowers its
    # window's chi-square by less than a quarter of min_delta_chi2 is dropped before any solve
    weight = _all_weights(
        problem, jnp.asarray(_dead(theta)), jnp.asarray(log_floor), win_f, win_b, win_n, 0.0
    )
    offsets = np.linspace(-GRID_BINS * dr, GRID_BINS * dr, 8 * GRID_BINS + 1)
    per_offset, rcs_at, gain = _initial_grid(
        problem, theta, log_floor, win_f, win_b, win_n, wdata, weight, real, offsets
    )
    hopeful = real & (gain >= 0.25 * min_delta_chi2)
    grid_dropped = int(real.sum() - hopeful.sum())
    pre_dropped = merged + grid_dropped
    if not hopeful.any():
        empty.dropped = pre_dropped
        return empty
    # the starts: the grid's best range offsets (at least a quarter bin apart) and their RCS
    picks = np.stack([_best_offsets(per_offset[t], starts, 2) for t in range(size)])
    start_r = theta[:, 0:1] + offsets[picks]
    start_rcs = np.take_along_axis(rcs_at, picks, axis=1)
    if grid_dropped:
        keep0 = hopeful[:size]
        start = theta[keep0]
        theta, log_floor, win, win_f, win_b, win_n, wdata, real = _prepare(
            problem,
            data,
            start,
            f0[keep0[: f0.size]],
            b0[keep0[: b0.size]],
            hf,
            hb,
            window_m,
            window_deg,
            mode,
        )
        size = theta.shape[0]
        n_kept = int(keep0.sum())
        start_r = np.concatenate([start_r[keep0], np.repeat(theta[n_kept:, 0:1], starts, 1)])
        start_rcs = np.concatenate(
            [start_rcs[keep0], np.full((size - n_kept, starts), DEAD_RCS_DB)]
        )
    theta[:, 2] = np.where(real, start_rcs[:, 0], DEAD_RCS_DB)
    tol = (rtol, atol)

    # 2. multi-start over sub-bin range offsets, neighbours held at their starts
    st = np.concatenate([theta, log_floor[:, None]], axis=1)
    st = np.repeat(st[:, None, :], starts, axis=1)
    st[:, :, 0] = start_r
    st[:, :, 2] = start_rcs
    th = jnp.asarray(theta)
    weight = _all_weights(problem, th, jnp.asarray(log_floor), win_f, win_b, win_n, 0.0)
    vals, chi2, _, _ = _local_fits(
        problem,
        th,
        jnp.asarray(log_floor),
        jnp.asarray(st),
        win_f,
        win_b,
        win_n,
        wdata,
        weight,
        max(8, max_steps // 2),
        tol,
    )
    best = np.array(vals)[np.arange(size), np.argmin(np.asarray(chi2), axis=1)]
    best[~real] = np.concatenate([theta, log_floor[:, None]], axis=1)[~real]

    # 3. mismatch variance by moments, new weights, refit every target from its best start
    vals, _, _, weight, _ = _refit(problem, best, win_f, win_b, win_n, wdata, real, max_steps, tol)
    best = np.array(vals)[:, 0]
    best[~real] = np.concatenate([theta, log_floor[:, None]], axis=1)[~real]

    # 4. prune duplicates, then false starts: two starts that converged to one target share its
    # power, so each one's removal costs little while the other stays; the stronger is kept and
    # the chi-square test runs with the weaker one gone (testing first dropped both)
    unique = _duplicates(best, real, dr)
    pruned = best[:, :3].copy()
    pruned[~unique, 2] = DEAD_RCS_DB
    th, lf = jnp.asarray(pruned), jnp.asarray(best[:, 3])
    with_t, without = (
        np.asarray(x) for x in _chi2_without(problem, th, lf, win_f, win_b, win_n, wdata, weight)
    )
    delta = without - with_t
    keep = _prune(best, delta, unique, min_delta_chi2, dr)
    dropped = pre_dropped + int(real.sum() - keep.sum())
    if not keep.any():
        empty.dropped = dropped
        return empty

    # 5. final fit of the survivors, re-windowed about their fitted positions
    kept = best[keep]
    m = kept.shape[0]
    size = _bucket(m)
    b1 = np.interp(kept[:, 0], phys_r, np.arange(phys_r.size))
    f1 = np.interp(kept[:, 1], phys_a, np.arange(phys_a.size))
    params = np.zeros((size, PARAMS))
    params[:, :3], _, win, win_f, win_b, win_n, wdata, real = _prepare(
        problem, data, kept[:, :3], f1, b1, hf, hb, window_m, window_deg, mode
    )
    params[:m, 2:] = kept[:, 2:]  # the fitted RCS and floor, not _prepare's starts
    vals, res, nsteps, weight, mismatch = _refit(
        problem, params, win_f, win_b, win_n, wdata, real, max_steps, tol
    )
    value = np.array(vals)[:, 0]
    value[~real] = params[~real]
    result = np.asarray(res)[:, 0].astype(int)
    steps = np.asarray(nsteps)[:, 0].astype(int)
    if throw and np.any(result[real] != 0):
        bad = np.flatnonzero(real & (result != 0))
        raise RuntimeError(
            f"the fit of target(s) {bad.tolist()} did not succeed: "
            + ", ".join(RESULT_NAMES[result[i]] for i in bad)
        )
    th, lf = jnp.asarray(value[:, :3]), jnp.asarray(value[:, 3])
    jtj = np.asarray(
        _local_jtj(problem, th, lf, jnp.asarray(value), win_f, win_b, win_n, wdata, weight),
        dtype=np.float64,
    )
    # 6. correlated residuals: A neighbouring pixels count as about one independent sample
    resid = np.asarray(_residual_maps(problem, th, lf, win_f, win_b, win_n, wdata, weight))
    live_w = np.asarray(weight) > 0
    area = np.array([correlation_area(np.where(live_w[i], resid[i], np.nan)) for i in range(m)])
    cov = np.full((m, PARAMS, PARAMS), np.nan)
    for i in range(m):
        try:
            cov[i] = np.linalg.inv(jtj[i]) * area[i]
        except np.linalg.LinAlgError:
            result[i] = RESULT_NAMES.index("singular")
    with_t, without = (
        np.asarray(x) for x in _chi2_without(problem, th, lf, win_f, win_b, win_n, wdata, weight)
    )
    live = np.asarray(weight).reshape(size, -1) > 0
    dof_t = np.maximum(live.sum(axis=1) - PARAMS, 1)
    chi2_dof = with_t / dof_t
    chi2_total = float(with_t[real].sum() / max(int(dof_t[real].sum()), 1))
    b_fit = np.interp(value[:, 0], phys_r, np.arange(phys_r.size))
    f_fit = np.interp(value[:, 1], phys_a, np.arange(phys_a.size))
    inside = (
        (b_fit >= win.bins[:, 0])
        & (b_fit <= win.bins[:, -1])
        & (f_fit >= win.frames[:, 0] - 0.5 * hf)
        & (f_fit <= win.frames[:, -1] + 0.5 * hf)
    )
    finite_cov = np.all(np.isfinite(cov), axis=(1, 2))
    ok = (result[:m] == 0) & (chi2_dof[:m] <= max_chi2_dof) & inside[:m] & finite_cov
    return FitSolution(
        range_m=value[:m, 0],
        angle_deg=value[:m, 1],
        rcs_dbsm=value[:m, 2],
        log_floor=value[:m, 3],
        covariance=cov,
        chi2_dof=chi2_dof[:m],
        delta_chi2=(without - with_t)[:m],
        result=result[:m],
        steps=steps[:m],
        chi2_dof_total=chi2_total,
        mismatch_var=np.asarray(mismatch)[:m],
        fit_ok=ok,
        corr_area=area,
        windows=Windows(win.frames[:m], win.bins[:m], win.data[:m]),
        mode=mode,
        dropped=dropped,
        window_name=window,
    )


def _initial_floor(wdata: np.ndarray, mean0: np.ndarray, mode: str) -> np.ndarray:
    """log floor scale from each window's median: magnitudes scale as sqrt(floor), power as it."""
    live = mean0 > 0
    out = np.zeros(wdata.shape[0])
    for t in range(wdata.shape[0]):
        d, m = wdata[t][live[t]], mean0[t][live[t]]
        if d.size and np.median(m) > 0 and np.median(d) > 0:
            ratio = np.median(d) / np.median(m)
            out[t] = np.log(ratio) * (1.0 if mode == "calibrated" else 2.0)
    return out


def _initial_grid(problem, theta, log_floor, win_f, win_b, win_n, wdata, weight, real, offsets):
    """Each target alone on a grid of range offsets and RCS values (no solve).

    Returns, per target, the chi-square of the best RCS at every offset (targets, offsets),
    that RCS, and how much the best grid point lowers the chi-square against no target: a
    start a bin or more off sees little of its target at the start itself, so the grid covers
    the detectors' range errors and the starts are its best points.
    """
    grid = np.concatenate([[DEAD_RCS_DB], np.arange(-50.0, 45.0, 5.0)])
    chi2 = np.asarray(
        _rcs_grid(
            problem,
            jnp.asarray(theta),
            jnp.asarray(log_floor),
            jnp.asarray(grid),
            jnp.asarray(offsets),
            win_f,
            win_b,
            win_n,
            wdata,
            weight,
        )
    )  # (targets, offsets, grid)
    best_rcs = np.argmin(chi2[:, :, 1:], axis=2) + 1
    per_offset = np.take_along_axis(chi2, best_rcs[:, :, None], axis=2)[:, :, 0]
    gain = chi2[:, 0, 0] - per_offset.min(axis=1)
    return per_offset, grid[best_rcs], np.where(real, gain, 0.0)


def _best_offsets(chi2: np.ndarray, k: int, gap: int) -> np.ndarray:
    """Indices of the k lowest values, each at least ``gap`` grid steps from those before."""
    chosen: list[int] = []
    for i in np.argsort(chi2, kind="stable"):
        if all(abs(int(i) - j) >= gap for j in chosen):
            chosen.append(int(i))
        if len(chosen) == k:
            break
    while len(chosen) < k:
        chosen.append(chosen[0])
    return np.array(chosen)


def _dead(theta: np.ndarray) -> np.ndarray:
    out = np.array(theta, dtype=float)
    out[:, 2] = DEAD_RCS_DB
    return out


def _prepare(problem, data, start, f0, b0, hf, hb, window_m, window_deg, mode):
    """Padded parameters, windows, neighbour lists and the floor's start for targets ``start``."""
    n = start.shape[0]
    size = _bucket(n)
    theta = _pad(start, size)
    theta[:n, 2] = 0.0
    f_pad = np.concatenate([f0, np.zeros(size - n)])
    b_pad = np.concatenate([b0, np.zeros(size - n)])
    win = _windows(data, f_pad, b_pad, hf, hb)
    win_f, win_b, wdata = jnp.asarray(win.frames), jnp.asarray(win.bins), jnp.asarray(win.data)
    real = np.arange(size) < n
    win_n = jnp.asarray(_neighbours(theta, real, window_m, window_deg))
    mean0 = jax.vmap(
        lambda f, b, nb: problem.window_model(jnp.asarray(_dead(theta)), 0.0, f, b, nb)[0]
    )(win_f, win_b, win_n)
    log_floor = _initial_floor(np.asarray(wdata), np.asarray(mean0), mode)
    return theta, log_floor, win, win_f, win_b, win_n, wdata, real


@eqx.filter_jit
def _rcs_grid(problem, theta, log_floor, grid, offsets, win_f, win_b, win_n, data, weight):
    def one(t, dr, rcs):
        th = theta.at[:, 2].set(DEAD_RCS_DB).at[t, 2].set(rcs).at[t, 0].add(dr)  # alone
        mean, _ = problem.window_model(th, log_floor[t], win_f[t], win_b[t], win_n[t])
        return jnp.sum(((data[t] - mean) * weight[t]) ** 2)

    t_idx = jnp.arange(theta.shape[0])
    return jax.vmap(lambda t: jax.vmap(lambda d: jax.vmap(lambda g: one(t, d, g))(grid))(offsets))(
        t_idx
    )


def _refit(problem, params, win_f, win_b, win_n, wdata, real, max_steps, tol):
    """Mismatch variance by moments and weights at ``params`` (targets, 4), then one solve of
    every target from there: values, result codes, steps, the weights and the mismatch."""
    th, lf = jnp.asarray(params[:, :3]), jnp.asarray(params[:, 3])
    mismatch = _mismatch(problem, th, lf, win_f, win_b, win_n, wdata, real)
    weight = _all_weights(problem, th, lf, win_f, win_b, win_n, mismatch)
    vals, _, res, steps = _local_fits(
        problem,
        th,
        lf,
        jnp.asarray(params[:, None, :]),
        win_f,
        win_b,
        win_n,
        wdata,
        weight,
        max_steps,
        tol,
    )
    return vals, res, steps, weight, mismatch


def _mismatch(problem, th, lf, win_f, win_b, win_n, wdata, real) -> jax.Array:
    """Each window's mismatch variance by moments: mean of (data - mean)^2 - var, at least 0.

    Per window, since what the model lacks (ground clutter, bright static returns) changes
    with range; padding windows get 0."""
    s, c = _raw_moments(problem, th, lf, win_f, win_b, win_n, wdata)
    v = np.maximum(np.asarray(s) / np.maximum(np.asarray(c), 1), 0.0)
    return jnp.asarray(np.where(real, v, 0.0))


def _duplicates(best: np.ndarray, real: np.ndarray, dr: float) -> np.ndarray:
    """Real targets that are not within a bin and 2 deg of a stronger (higher RCS) one."""
    keep = real & np.all(np.isfinite(best), axis=1)
    for i in np.argsort(-np.where(keep, best[:, 2], -np.inf)):
        if not keep[i]:
            continue
        near = (np.abs(best[:, 0] - best[i, 0]) < dr) & (np.abs(best[:, 1] - best[i, 1]) < 2.0)
        near[i] = False
        keep &= ~(near & (best[:, 2] <= best[i, 2]))
    return keep


def _prune(best: np.ndarray, delta: np.ndarray, real: np.ndarray, min_delta: float, dr: float):
    keep = real & (delta >= min_delta) & np.all(np.isfinite(best), axis=1)
    order = np.argsort(-np.where(keep, delta, -np.inf))
    for i_pos, i in enumerate(order):
        if not keep[i]:
            continue
        for j in order[i_pos + 1 :]:
            if keep[j] and abs(best[i, 0] - best[j, 0]) < dr and abs(best[i, 1] - best[j, 1]) < 2.0:
                keep[j] = False
    return keep


def _neighbours(theta: np.ndarray, real: np.ndarray, window_m: float, window_deg: float):
    """Each target first, then its nearest others (range in window_m, angle in 2 window_deg):
    the targets whose echoes a window's model sums. Padding targets list only themselves."""
    size = theta.shape[0]
    k = min(NEIGHBOURS, size)
    d = ((theta[:, None, 0] - theta[None, :, 0]) / window_m) ** 2 + (
        (theta[:, None, 1] - theta[None, :, 1]) / (2.0 * window_deg)
    ) ** 2
    d = np.where(real[None, :] & real[:, None], d, np.inf)
    np.fill_diagonal(d, -1.0)
    out = np.argsort(d, axis=1, kind="stable")[:, :k]
    # a padding target or a missing neighbour: point at a padding slot (no power) or self
    pad = np.flatnonzero(~real)
    fill = pad[0] if pad.size else None
    for t in range(size):
        for j in range(1, k):
            if not np.isfinite(d[t, out[t, j]]):
                out[t, j] = fill if fill is not None else t
    return out
