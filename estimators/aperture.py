"""The rotor arm's synthetic aperture, the pieces :mod:`estimators.focus` and
:mod:`estimators.coherent` share: the steering vector of a point seen from the antenna on the arm
(:func:`~estimators.aperture.steering`), its correlation with a map's complex range profiles
(:func:`~estimators.aperture.correlate`, :func:`~estimators.aperture.statistic`), the profiles
with the static part taken out (:func:`~estimators.aperture.moving`), the frames' boresights with
the lost ones marked (:func:`~estimators.aperture.frame_angles`), and the focus of one detection
on a grid of azimuths refined by a parabola with its Cramer-Rao SD
(:func:`~estimators.aperture.focus_one`). The method and its assumptions are described in
:mod:`estimators.focus`.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pandas as pd
import xarray as xr

from rotsim import config as cfgmod
from rotsim.constants import SPEED_OF_LIGHT
from rotsim.dataset import check_map, profiles
from rotsim.signal import Radar

__all__ = [
    "MIN_DEFLECTION",
    "beam_gain",
    "check_positions",
    "correlate",
    "focus_one",
    "frame_angles",
    "moving",
    "statistic",
    "steering",
    "sweep_grid",
]

MIN_DEFLECTION = 25.0  # as the fit's keep rule: 25 independent samples, z = 5
COARSE_DEG = 0.25  # a fifth of the focus's half-width (1.3 deg on the paper's rotor)
STEP_DEG = 0.01
DIFF_RAD = 1e-5  # the steering's derivative by central differences


def steering(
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
    the profiles are. A NaN frame angle is a lost frame (:func:`frame_angles`): 0 there,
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
    gain = beam_gain(radar, az)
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


def beam_gain(radar: Radar, az: np.ndarray) -> np.ndarray:
    """The beam's gain at azimuths ``az`` (rad, elevation 0), evaluated on arrays padded to a
    power of two so that XLA compiles a handful of shapes, not one per call."""
    flat = np.ravel(az)
    size = 1 << max(12, (flat.size - 1).bit_length())
    padded = jnp.asarray(np.pad(flat, (0, size - flat.size)))
    g = np.asarray(radar.beam.gain(padded, jnp.zeros(size, padded.dtype)), float)
    return g[: flat.size].reshape(np.shape(az))


def correlate(s: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per angle, receiver and bin: ``|s_j^H z_jb|^2 / |s_j|^2``, the correlation ``s_j^H
    z_jb`` and ``|s_j|^2`` (angles, rx). ``s``: (angles, rx, frames); ``z``: (rx, frames, bins)."""
    corr = np.einsum("arf,rfb->arb", s.conj(), z)
    norm = np.sum(np.abs(s) ** 2, axis=-1)
    return np.abs(corr) ** 2 / norm[..., None], corr, norm


def statistic(s: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per angle: the profiled likelihood ``sum_jb |s_j^H z_jb|^2 / |s_j|^2``, the amplitudes
    (angles, rx, bins) and ``|s_j|^2`` (angles, rx)."""
    power, corr, norm = correlate(s, z)
    return np.sum(power, axis=(1, 2)), corr / norm[..., None], norm


def check_positions(table, name: str) -> None:
    """A clear error unless ``table`` is a DataFrame with ``range_m`` and ``angle_deg``."""
    if not isinstance(table, pd.DataFrame):
        raise TypeError(f"{name} is a {type(table).__name__}, expected a DataFrame")
    for col in ("range_m", "angle_deg"):
        if col not in table.columns:
            raise ValueError(f"{name} has no column {col!r}: expected range_m and angle_deg")


def moving(ds: xr.Dataset, background: xr.Dataset | None) -> np.ndarray:
    """The map's profiles (rx, frame, bin) less the background's and each bin's sweep mean."""
    ds = check_map(ds)
    z = finite(profiles(ds), "map")
    if background is not None:
        zb = finite(profiles(check_map(background, "background"), "background"), "background")
        if zb.shape != z.shape or not np.allclose(
            background["frame_deg"].values, ds["frame_deg"].values
        ):
            raise ValueError(
                f"background profiles have shape {zb.shape}, the map's {z.shape} (or other "
                "frame angles): expected the same sweep of the same site"
            )
        z = z - zb
    lost = ~np.isfinite(frame_angles(ds, background))
    # what stays over the whole sweep is not a target the beam crosses (the leakage, its drift)
    z = z - z[:, ~lost].mean(axis=1, keepdims=True)
    z[:, lost] = 0.0  # a frame whose every chirp was lost holds no measurement
    return z


def finite(z: np.ndarray, name: str) -> np.ndarray:
    bad = ~np.isfinite(z)
    if bad.any():
        r, f, b = (int(v[0]) for v in np.nonzero(bad))
        raise ValueError(
            f"{name}.profile holds {int(bad.sum())} non-finite values (the first at rx {r}, "
            f"frame {f}, bin {b}): expected finite complex profiles"
        )
    return z


def frame_angles(ds: xr.Dataset, background: xr.Dataset | None = None) -> np.ndarray:
    """Each frame's boresight (rad), NaN where the map's or the background's frame was lost
    whole: :func:`steering` leaves such frames out, as :func:`moving` zeroes them."""
    lost = lost_frames(ds)
    if background is not None:
        lost = lost | lost_frames(background)
    return np.where(lost, np.nan, np.radians(ds["frame_deg"].values))


def lost_frames(ds: xr.Dataset) -> np.ndarray:
    """The frames of a capture whose chirps were all lost (``chirps_used`` 0)."""
    if "chirps_used" not in ds:
        return np.zeros(ds.sizes["frame"], dtype=bool)
    return np.asarray(ds["chirps_used"].values) == 0


def sweep_grid(cfg: cfgmod.RadarConfig, step_deg: float) -> np.ndarray:
    """The sweep's azimuths (deg), ``step_deg`` apart from its lower end, either direction."""
    lo = float(cfg.start_deg)
    hi = lo + float(cfg.direction) * float(cfg.fov_deg)
    return np.arange(min(lo, hi), max(lo, hi) + 1e-9, step_deg)


def focus_one(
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
        int(math.ceil(2.0 * half_width_deg / COARSE_DEG)) + 1,
    )
    t, _, _ = statistic(steering(radar, frame_rad, np.radians(coarse), range_m), zz)
    i = int(np.argmax(t))
    if i in (0, len(t) - 1):
        # the peak is on the window's edge: follow it once, a further half-width that way
        # (the magnitude fit can be more than a beam SD off a glinting body)
        side = -1.0 if i == 0 else 1.0
        coarse = coarse + side * half_width_deg
        t, _, _ = statistic(steering(radar, frame_rad, np.radians(coarse), range_m), zz)
        i = int(np.argmax(t))
    grid_deg = coarse
    interior = 0 < i < len(t) - 1
    if interior:
        # then finely between the coarse peak's neighbours
        grid_deg = np.arange(coarse[i - 1], coarse[i + 1] + 1e-9, STEP_DEG)
        t, _, _ = statistic(steering(radar, frame_rad, np.radians(grid_deg), range_m), zz)
        i = int(np.argmax(t))
        interior = 0 < i < len(t) - 1
    if interior:
        # a parabola through the peak and its neighbours
        y0, y1, y2 = t[i - 1], t[i], t[i + 1]
        den = y0 - 2.0 * y1 + y2
        shift = 0.5 * (y0 - y2) / den if den < 0.0 else 0.0
        est = float(grid_deg[i] + shift * STEP_DEG)
    else:
        est = float(grid_deg[i])
    th = np.radians([est - math.degrees(DIFF_RAD), est, est + math.degrees(DIFF_RAD)])
    s = steering(radar, frame_rad, th, range_m)
    _, amp, norm = statistic(s[1:2], zz)
    s0, ds_ = s[1], (s[2] - s[0]) / (2.0 * DIFF_RAD)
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
