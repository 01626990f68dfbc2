"""Azimuth from the rotor arm's synthetic aperture: the profiles' phase focused per target.

The antenna sits off the rotor axis, so a static point's round-trip path, and its phase, change
as the beam crosses it. :func:`focus_detections` matches each detection's complex profiles
(:func:`rotsim.dataset.profiles`) to that phase history on a grid of azimuths about the fit's,
with each receiver's and bin's amplitude free, refines the peak, and gives its Cramer-Rao SD
and a ``focus_ok`` verdict. It models the arm's turn of a body's scatterers' phases, which makes
the magnitude map's glint, and needs targets still to a fraction of a wavelength over the beam's
dwell. The phase history, the statistic, the assumptions and the references are documented in
:doc:`/estimators/focus`.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pandas as pd
import xarray as xr

from rotsim import config as cfgmod
from rotsim import glint as glintmod
from rotsim.constants import SPEED_OF_LIGHT
from rotsim.dataset import check_map, profiles
from rotsim.signal import Radar

__all__ = ["FOCUS_COLUMNS", "MIN_DEFLECTION", "focus_detections", "resolution_deg", "scan"]

FOCUS_COLUMNS = ["angle_deg", "angle_sd", "focus_deflection", "coherence", "focus_ok"]
MIN_DEFLECTION = 25.0  # as the fit's keep rule: 25 independent samples, z = 5
_COARSE_DEG = 0.25  # a fifth of the focus's half-width (1.3 deg on the paper's rotor)
_STEP_DEG = 0.01
_DIFF_RAD = 1e-5  # the steering's derivative by central differences


def _steering(
    radar: Radar,
    frame_rad: np.ndarray,
    theta_rad: np.ndarray,
    range_m: float,
    *,
    demean: bool = True,
) -> np.ndarray:
    """(angles, rx, frames): the two-way amplitude beam times the round trip's phase from the
    antenna on the arm to a point at ``range_m`` and each azimuth, at the radar's height
    (exact, not the far field's ``-arm cos``: the arm's square over the range is 0.1-0.2 rad
    at 5-7 m), and the receivers' ``j d sin``. ``demean``: less its mean over the frames, as
    the profiles are. A NaN frame angle is a lost frame (``_frame_angles``): 0 there,
    and left out of the mean."""
    cfg = radar.config
    keep = np.isfinite(frame_rad)
    frame_rad = np.where(keep, frame_rad, 0.0)
    off = frame_rad[None, :] - theta_rad[:, None]
    arm = float(cfg.arm_m)
    # the point seen from the antenna: its path and its azimuth off the boresight
    x, y = range_m * np.cos(off) - arm, range_m * np.sin(off)
    path = np.hypot(x, y)
    az = np.arctan2(y, x)
    gain = _gain(radar, az)
    # a range bin's phase follows the path at the sampled window's middle frequency: the
    # carrier's f0, the ramp's slope times the ADC start, and the window's own linear phase
    mid_hz = float(cfg.f0_hz) + float(cfg.slope_hz_per_s) * (
        float(cfg.adc_start_s) + 0.5 * (cfg.samples - 1) / float(cfg.sample_rate_hz)
    )
    k = 2.0 * math.pi * mid_hz / SPEED_OF_LIGHT
    d = float(cfgmod.rx_spacing(cfg))
    j = np.arange(cfg.rx)[None, :, None]
    kr = 2.0 * math.pi / float(cfgmod.wavelength(cfg))  # the receivers' phase is the carrier's
    phase = 2.0 * k * (path - range_m)[:, None, :] + kr * d * j * np.sin(az)[:, None, :]
    s = gain[:, None, :] * np.exp(1j * phase)
    # each bin's mean over the sweep is taken out of the profiles: so out of the steering too
    # (a constant per receiver and bin, a nuisance fitted with the amplitude)
    if demean:
        s = s - s[..., keep].mean(axis=-1, keepdims=True)
    return np.where(keep, s, 0.0)


def _gain(radar: Radar, az: np.ndarray) -> np.ndarray:
    """The beam's gain at azimuths ``az`` (rad, elevation 0), evaluated on arrays padded to a
    power of two so that XLA compiles a handful of shapes, not one per call."""
    flat = np.ravel(az)
    size = 1 << max(12, (flat.size - 1).bit_length())
    padded = jnp.asarray(np.pad(flat, (0, size - flat.size)))
    g = np.asarray(radar.beam.gain(padded, jnp.zeros(size, padded.dtype)), float)
    return g[: flat.size].reshape(np.shape(az))


def _correlate(s: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per angle, receiver and bin: ``|s_j^H z_jb|^2 / |s_j|^2``, the correlation ``s_j^H
    z_jb`` and ``|s_j|^2`` (angles, rx). ``s``: (angles, rx, frames); ``z``: (rx, frames, bins)."""
    corr = np.einsum("arf,rfb->arb", s.conj(), z)
    norm = np.sum(np.abs(s) ** 2, axis=-1)
    return np.abs(corr) ** 2 / norm[..., None], corr, norm


def _statistic(s: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per angle: the profiled likelihood ``sum_jb |s_j^H z_jb|^2 / |s_j|^2``, the amplitudes
    (angles, rx, bins) and ``|s_j|^2`` (angles, rx)."""
    power, corr, norm = _correlate(s, z)
    return np.sum(power, axis=(1, 2)), corr / norm[..., None], norm


def resolution_deg(radar: Radar | None = None) -> float:
    """Half-power half-width (deg) of the focused response of a far point at the middle of a
    sweep (the statistic against azimuth, noise-free, one bin).

    Examples
    --------
    >>> round(resolution_deg(), 2)  # the paper's rotor: 0.05 m arm, 77 GHz, 44-deg beam
    1.27
    """
    radar = Radar() if radar is None else radar
    frames = np.radians(np.arange(-90.0, 90.0, 0.05))
    s0 = _steering(radar, frames, np.zeros(1), 1e3)
    z = np.transpose(s0, (1, 2, 0))  # the point itself, amplitude 1 in every receiver

    def response(deg: float) -> float:
        return float(_statistic(_steering(radar, frames, np.radians([deg]), 1e3), z)[0][0])

    half = 0.5 * response(0.0)
    lo, hi = 0.0, 20.0
    if response(hi) > half:
        raise ValueError("the focused response does not fall to half within 20 deg")
    for _ in range(30):  # bisection to 2e-8 deg: the response falls monotonically to there
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if response(mid) > half else (lo, mid)
    return 0.5 * (lo + hi)


def focus_detections(
    ds: xr.Dataset,
    detections: pd.DataFrame,
    *,
    radar: Radar | None = None,
    background: xr.Dataset | None = None,
    half_width_deg: float | None = None,
    bins: int = 1,
) -> pd.DataFrame:
    """Focus each detection's azimuth on the map's complex profiles (module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        A map with ``profile`` (:func:`rotsim.maps.range_angle_map` with ``profiles=True``).
    detections : pandas.DataFrame
        ``range_m`` (slant range) and ``angle_deg`` (physical azimuth) per target, e.g. the
        fit's (:func:`estimators.refine.detect_refined`). Rows with a NaN are left out (NaN).
    radar : Radar, optional
        The radar (beam, arm, receivers); default the map's configuration with the default beam.
    background : xarray.Dataset, optional
        A map of the same site without the targets, same sweep, with profiles: subtracted as
        complex profiles, which removes the static returns that share a target's bin.
    half_width_deg : float, optional
        The search about each detection's azimuth; default the two-way power beam's SD.
    bins : int
        Range bins on each side of the detection's bin that join its statistic (default 1).

    Returns
    -------
    pandas.DataFrame
        ``FOCUS_COLUMNS``, a row per detection in order: the focused azimuth (deg), its
        Cramer-Rao SD (deg), the deflection, the share of the beam's frames' power the focus
        holds (``coherence``, 1 for a point without noise) and ``focus_ok``.

    Examples
    --------
    >>> import jax, pandas as pd
    >>> from rotsim import maps, signal
    >>> from rotsim.config import RadarConfig
    >>> from rotsim.targets import PointTarget, scene_scatterers
    >>> radar = signal.with_config(signal.Radar(), RadarConfig(start_deg=60.0, fov_deg=60.0,
    ...                                                        frames=267, chirps=16))
    >>> scat = scene_scatterers([PointTarget(6.0, 93.3, rcs_dbsm=0.0)])
    >>> ds = maps.range_angle_map(signal.simulate(radar, scat, jax.random.key(0)),
    ...                           radar.config, profiles=True)
    >>> out = focus_detections(ds, pd.DataFrame({"range_m": [6.0], "angle_deg": [90.0]}),
    ...                        radar=radar)
    >>> bool(out.focus_ok[0]), bool(abs(out.angle_deg[0] - 93.3) < 0.1)
    (True, True)
    """
    _check_positions(detections, "detections")
    if not (isinstance(bins, int) and 0 <= bins <= 8):
        raise ValueError(f"bins is {bins!r}, expected an int from 0 to 8")
    z = _moving(ds, background)
    if radar is None:
        from estimators.fit import map_radar

        radar = map_radar(ds, None)
    beam_sd = math.degrees(glintmod.beam_sigma_rad(radar.beam))
    if half_width_deg is None:
        half_width_deg = beam_sd
    if not (math.isfinite(half_width_deg) and half_width_deg > 0.0):
        raise ValueError(f"half_width_deg is {half_width_deg!r}, expected a width > 0")
    frame_rad = _frame_angles(ds, background)
    bin_m = ds["bin_m"].values
    step = bin_m[1] - bin_m[0]
    rows = []
    for r, a in detections[["range_m", "angle_deg"]].to_numpy(float):
        rows.append(
            _focus_one(radar, frame_rad, z, r, a, step, bins, half_width_deg, beam_sd)
            if np.isfinite(r) and np.isfinite(a) and r >= 0.0
            else (math.nan, math.nan, math.nan, math.nan, False)
        )
    return pd.DataFrame(rows, columns=FOCUS_COLUMNS, index=detections.index).astype(
        {"focus_ok": bool}
    )


def _check_positions(table, name: str) -> None:
    """A clear error unless ``table`` is a DataFrame with ``range_m`` and ``angle_deg``."""
    if not isinstance(table, pd.DataFrame):
        raise TypeError(f"{name} is a {type(table).__name__}, expected a DataFrame")
    for col in ("range_m", "angle_deg"):
        if col not in table.columns:
            raise ValueError(f"{name} has no column {col!r}: expected range_m and angle_deg")


def _moving(ds: xr.Dataset, background: xr.Dataset | None) -> np.ndarray:
    """The map's profiles (rx, frame, bin) less the background's and each bin's sweep mean."""
    ds = check_map(ds)
    z = _finite(profiles(ds), "map")
    if background is not None:
        zb = _finite(profiles(check_map(background, "background"), "background"), "background")
        if zb.shape != z.shape or not np.allclose(
            background["frame_deg"].values, ds["frame_deg"].values
        ):
            raise ValueError(
                f"background profiles have shape {zb.shape}, the map's {z.shape} (or other "
                "frame angles): expected the same sweep of the same site"
            )
        z = z - zb
    lost = ~np.isfinite(_frame_angles(ds, background))
    # what stays over the whole sweep is not a target the beam crosses (the leakage, its drift)
    z = z - z[:, ~lost].mean(axis=1, keepdims=True)
    z[:, lost] = 0.0  # a frame whose every chirp was lost holds no measurement
    return z


def _finite(z: np.ndarray, name: str) -> np.ndarray:
    bad = ~np.isfinite(z)
    if bad.any():
        r, f, b = (int(v[0]) for v in np.nonzero(bad))
        raise ValueError(
            f"{name}.profile holds {int(bad.sum())} non-finite values (the first at rx {r}, "
            f"frame {f}, bin {b}): expected finite complex profiles"
        )
    return z


def _frame_angles(ds: xr.Dataset, background: xr.Dataset | None = None) -> np.ndarray:
    """Each frame's boresight (rad), NaN where the map's or the background's frame was lost
    whole: ``_steering`` leaves such frames out, as ``_moving`` zeroes them."""
    lost = _lost_frames(ds)
    if background is not None:
        lost = lost | _lost_frames(background)
    return np.where(lost, np.nan, np.radians(ds["frame_deg"].values))


def _lost_frames(ds: xr.Dataset) -> np.ndarray:
    """The frames of a capture whose chirps were all lost (``chirps_used`` 0)."""
    if "chirps_used" not in ds:
        return np.zeros(ds.sizes["frame"], dtype=bool)
    return np.asarray(ds["chirps_used"].values) == 0


def scan(
    ds: xr.Dataset,
    *,
    radar: Radar | None = None,
    background: xr.Dataset | None = None,
    bins: int = 1,
    step_deg: float = _COARSE_DEG,
) -> xr.DataArray:
    """The focused statistic over every bin and azimuth of the sweep, each bin whitened by its
    own noise: the focused statistic of each bin alone (:mod:`estimators.coherent` detects on a
    range-matched form of it).

    Each bin's noise variance is the median of ``|z|^2`` over its frames and receivers over
    ``ln 2`` (an exponential's median; a target fills few of a bin's frames). The steering is
    the far field's (the near-field term costs under 1% of a 5-m point's statistic). Where
    only noise is, the value's mean is ``rx (2 bins + 1)`` (the ``dof`` attribute) and a point
    adds its deflection. With ``bins=0`` it is a Gamma variable of shape ``rx`` and scale 1;
    with neighbours it is wider than that Gamma of shape ``dof``, since the window correlates
    adjacent bins (0.7 for the Hann window: variance 18 against 12 with ``bins=1``).

    Returns
    -------
    xarray.DataArray
        Over (``angle``, ``bin``) with ``angle_deg`` (the sweep, ``step_deg`` apart) and
        ``range_m`` (the profiles' ``bin_m``).

    Examples
    --------
    >>> import jax
    >>> from rotsim import maps, signal
    >>> from rotsim.config import RadarConfig
    >>> from rotsim.targets import PointTarget, scene_scatterers
    >>> radar = signal.with_config(signal.Radar(), RadarConfig(start_deg=60.0, fov_deg=60.0,
    ...                                                        frames=267, chirps=16))
    >>> scat = scene_scatterers([PointTarget(6.0, 93.3, rcs_dbsm=-10.0)])
    >>> ds = maps.range_angle_map(signal.simulate(radar, scat, jax.random.key(0)),
    ...                           radar.config, profiles=True)
    >>> t = scan(ds, radar=radar).isel(bin=slice(24, None))
    >>> peak = t.where(t == t.max(), drop=True)
    >>> float(peak.angle_deg[0]), round(float(peak.range_m[0]), 2)
    (93.25, 5.86)
    """
    z = _moving(ds, background)
    if not (isinstance(bins, int) and 0 <= bins <= 8):
        raise ValueError(f"bins is {bins!r}, expected an int from 0 to 8")
    if not (math.isfinite(step_deg) and 0.0 < step_deg <= 5.0):
        raise ValueError(f"step_deg is {step_deg!r}, expected a step in (0, 5] deg")
    if radar is None:
        from estimators.fit import map_radar

        radar = map_radar(ds, None)
    cfg = radar.config
    frame_rad = _frame_angles(ds, background)
    grid = _sweep_grid(cfg, step_deg)
    sigma2 = np.median(np.abs(z[:, np.isfinite(frame_rad)]) ** 2, axis=(0, 1)) / math.log(2.0)
    zw = z / np.sqrt(np.where(sigma2 > 0.0, sigma2, np.inf))[None, None, :]
    s = _steering(radar, frame_rad, np.radians(grid), 1e3)
    t = np.sum(_correlate(s, zw)[0], axis=1)  # (angles, bins)
    # each bin with its neighbours' statistic: the sum over a window of 2 bins + 1
    kernel = np.ones(2 * bins + 1)
    t = np.apply_along_axis(lambda v: np.convolve(v, kernel, mode="same"), 1, t)
    return xr.DataArray(
        t,
        dims=("angle", "bin"),
        coords={"angle_deg": ("angle", grid), "range_m": ("bin", ds["bin_m"].values)},
        attrs={"dof": cfg.rx * (2 * bins + 1), "quantity": "focused statistic / noise"},
    )


def _sweep_grid(cfg: cfgmod.RadarConfig, step_deg: float) -> np.ndarray:
    """The sweep's azimuths (deg), ``step_deg`` apart from its lower end, either direction."""
    lo = float(cfg.start_deg)
    hi = lo + float(cfg.direction) * float(cfg.fov_deg)
    return np.arange(min(lo, hi), max(lo, hi) + 1e-9, step_deg)


def _focus_one(
    radar: Radar,
    frame_rad: np.ndarray,
    z: np.ndarray,
    range_m: float,
    angle_deg: float,
    step_m: float,
    bins: int,
    half_width_deg: float,
    beam_sd_deg: float,
) -> tuple[float, float, float, float, bool]:
    b0 = int(round(range_m / step_m))
    lo, hi = max(b0 - bins, 0), min(b0 + bins + 1, z.shape[2])
    if lo >= hi:
        return (math.nan, math.nan, math.nan, math.nan, False)
    zz = z[:, :, lo:hi]
    coarse = np.linspace(
        angle_deg - half_width_deg,
        angle_deg + half_width_deg,
        int(math.ceil(2.0 * half_width_deg / _COARSE_DEG)) + 1,
    )
    t, _, _ = _statistic(_steering(radar, frame_rad, np.radians(coarse), range_m), zz)
    i = int(np.argmax(t))
    if i in (0, len(t) - 1):
        # the peak is on the window's edge: follow it once, a further half-width that way
        # (the magnitude fit can be more than a beam SD off a glinting body)
        side = -1.0 if i == 0 else 1.0
        coarse = coarse + side * half_width_deg
        t, _, _ = _statistic(_steering(radar, frame_rad, np.radians(coarse), range_m), zz)
        i = int(np.argmax(t))
    grid_deg = coarse
    interior = 0 < i < len(t) - 1
    if interior:
        # then finely between the coarse peak's neighbours
        grid_deg = np.arange(coarse[i - 1], coarse[i + 1] + 1e-9, _STEP_DEG)
        t, _, _ = _statistic(_steering(radar, frame_rad, np.radians(grid_deg), range_m), zz)
        i = int(np.argmax(t))
        interior = 0 < i < len(t) - 1
    if interior:
        # a parabola through the peak and its neighbours
        y0, y1, y2 = t[i - 1], t[i], t[i + 1]
        den = y0 - 2.0 * y1 + y2
        shift = 0.5 * (y0 - y2) / den if den < 0.0 else 0.0
        est = float(grid_deg[i] + shift * _STEP_DEG)
    else:
        est = float(grid_deg[i])
    th = np.radians([est - math.degrees(_DIFF_RAD), est, est + math.degrees(_DIFF_RAD)])
    s = _steering(radar, frame_rad, th, range_m)
    _, amp, norm = _statistic(s[1:2], zz)
    s0, ds_ = s[1], (s[2] - s[0]) / (2.0 * _DIFF_RAD)
    # the residuals over the beam's frames (within two of its two-way SDs) give the noise and
    # the clutter left there, as the target sees them
    support = np.abs(np.degrees(frame_rad) - est) <= 2.0 * beam_sd_deg
    resid = zz[:, support, :] - amp[0][:, None, :] * s0[:, support, None]
    n = resid.size - amp[0].size  # complex samples less the complex amplitudes fitted
    sigma2 = float(np.sum(np.abs(resid) ** 2) / max(n, 1))
    # Fisher information of the azimuth with each (rx, bin) amplitude free
    cross = np.abs(np.sum(s0.conj() * ds_, axis=-1)) ** 2
    proj = np.sum(np.abs(ds_) ** 2, axis=-1) - cross / norm[0]
    fisher = 2.0 / sigma2 * float(np.sum(np.abs(amp[0]) ** 2 * proj[:, None]))
    held = float(np.sum(np.abs(amp[0]) ** 2 * norm[0][:, None]))
    deflection = held / sigma2
    total = float(np.sum(np.abs(zz[:, support, :]) ** 2))
    coherence = held / total if total > 0 else math.nan
    sd = math.degrees(1.0 / math.sqrt(fisher)) if fisher > 0.0 else math.inf
    ok = bool(interior and deflection >= MIN_DEFLECTION)
    return (est, sd, deflection, coherence, ok)
