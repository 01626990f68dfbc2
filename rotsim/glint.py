"""Glint: how far a body's interfering scatterers move its apparent azimuth and range.

A body is several scatterers whose echoes add in amplitude. Near the azimuth ``theta_c`` of
their power-weighted centre, scatterer ``i`` (power weight ``p_i``, azimuth ``theta_i``, random
phase) contributes to the profile across the sweep with a log-amplitude that changes with the
boresight ``phi`` at the complex rate ``c_i = (theta_i - theta_c) (1 / (2 w^2) + i k_arm)``:

- ``1 / (2 w^2)``: the two-way amplitude pattern leans towards the scatterer (``w`` the
  standard deviation of the two-way power pattern, a Gaussian of the same half-power width);
- ``k_arm = 4 pi arm / lambda``: with the antenna ``arm`` off the rotor axis, the round trip
  to a scatterer ``d theta`` off the centre changes by ``2 arm d theta`` per radian of turn
  (:func:`rotsim.geometry.antenna_position`), which turns its phase against the others'.

With many comparable scatterers the sum ``Z`` and its derivative are independent complex
Gaussians (for a Swerling I body at any count, whose gains are circular Gaussian:
:func:`rotsim.signal.scatterer_gains`), and a beam-shaped fit peaks where the profile's
log-slope is cancelled by the beam's, at ``theta_c + w^2 d ln|Z|^2 / d phi``. That shift is

    ``scale * X``, ``scale = sigma_theta sqrt(1 + (2 w^2 k_arm)^2)``,

with ``sigma_theta`` the body's power-weighted RMS azimuth spread and ``X`` the real part of
the ratio of two independent standard complex normals: density ``(1 + x^2)^(-3/2) / 2``, a
Student t with 2 degrees of freedom over ``sqrt 2``, median ``|X|`` 0.577, 90% of ``|X|``
under 2.065, infinite variance. With the arm at zero this is the classic glint (the apparent
azimuth off the centre by ``X`` times the body's spread); on this rotor (0.05 m arm, 77 GHz,
44 deg beam) the arm multiplies it by about 17. Along range the same argument with the range
response in place of the beam gives ``sigma_r X`` (no arm term: the arm moves every
scatterer's range alike).

Assumptions, and where they fail: small shifts (``sigma_theta k_arm w`` well under 1; where
it nears 1 the beam bounds the shift and the tails are lighter than ``X``'s: the Monte Carlo
table of :func:`shift_quantiles` holds that regime, used with ``beam_sigma=``), and a body of
many comparable scatterers (one dominant scatterer, as a car's specular face, glints less:
the intervals of :func:`interval_halfwidth` are then conservative, too wide).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike
from scipy import special

from rotsim import config as cfgmod
from rotsim import echoes
from rotsim.beam import AbstractBeam
from rotsim.config import RadarConfig
from rotsim.echoes import Scatterers
from rotsim.signal import Radar

__all__ = [
    "Spread",
    "angle_scale_deg",
    "arm_factor",
    "beam_sigma_rad",
    "body_spread",
    "cdf",
    "interval_halfwidth",
    "quantile",
    "shift_levels",
    "shift_quantiles",
]

_GRID = 4000  # midpoints over E's probability, for the interval's integral


@dataclasses.dataclass(frozen=True)
class Spread:
    """A prior on the bodies' size: the power-weighted RMS spread of their scatterers across
    the line of sight (``lateral_m``) and along it (``depth_m``, slant range), in metres.

    The estimators see a body's range and azimuth, not its size, so glint-aware intervals
    (``glint=`` of :func:`estimators.refine.detect_refined`) need it given.
    """

    lateral_m: float
    depth_m: float

    def __post_init__(self) -> None:
        for name in ("lateral_m", "depth_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} is {v!r}, expected a finite spread >= 0 in metres")


def body_spread(
    cfg: RadarConfig, beam: AbstractBeam, scat: Scatterers
) -> tuple[np.ndarray, np.ndarray]:
    """Each target's power-weighted RMS spread across the line of sight and along it (m).

    The weights are :func:`rotsim.echoes.measurable`'s (each scatterer's power with the beam
    on it), so the spreads are about the measurable range and azimuth: lateral is the
    azimuth spread (rad) times the weighted ground range, depth the slant-range spread.
    """
    w, slant, az = (np.asarray(x, dtype=float) for x in echoes.measurable_weights(cfg, beam, scat))
    pos = np.asarray(scat.pos, dtype=float)
    ground = np.hypot(pos[:, 0], pos[:, 1])
    target = np.asarray(scat.target)
    n = scat.targets
    lateral, depth = np.zeros(n), np.zeros(n)
    for t in range(n):
        m = target == t
        wt = w[m] / w[m].sum()
        centre = np.angle(np.sum(wt * np.exp(1j * az[m])))
        d_az = np.angle(np.exp(1j * (az[m] - centre)))  # wrapped about the centre
        lateral[t] = math.sqrt(float(np.sum(wt * d_az**2))) * float(np.sum(wt * ground[m]))
        mean_r = float(np.sum(wt * slant[m]))
        depth[t] = math.sqrt(float(np.sum(wt * (slant[m] - mean_r) ** 2)))
    return lateral, depth


def cdf(x: ArrayLike) -> np.ndarray:
    """The glint variable's CDF, ``(1 + x / sqrt(1 + x^2)) / 2``."""
    x = np.asarray(x, dtype=float)
    return 0.5 * (1.0 + x / np.sqrt(1.0 + x * x))


def quantile(p: ArrayLike) -> np.ndarray:
    """The inverse of :func:`cdf`: ``v / sqrt(1 - v^2)`` with ``v = 2 p - 1``."""
    p = np.asarray(p, dtype=float)
    if np.any((p < 0.0) | (p > 1.0)):
        raise ValueError(f"p is {p!r}, expected probabilities in [0, 1]")
    v = 2.0 * p - 1.0
    with np.errstate(divide="ignore"):
        return v / np.sqrt(1.0 - v * v)


def beam_sigma_rad(beam: AbstractBeam) -> float:
    """Standard deviation (rad) of the Gaussian with the two-way power pattern's half-power
    width in azimuth (``gain**2`` falls to 1/2 at ``sqrt(2 ln 2)`` of it)."""
    az = jnp.radians(jnp.linspace(0.0, 90.0, 9001))
    two_way = np.asarray(beam.gain(az, jnp.zeros_like(az)), dtype=float) ** 2
    az = np.asarray(az, dtype=float)
    below = np.flatnonzero(two_way <= 0.5)
    if below.size == 0 or below[0] == 0:
        raise ValueError("the beam's two-way power pattern does not fall to half within 90 deg")
    i = int(below[0])
    # linear between the grid points about the crossing
    half = az[i - 1] + (two_way[i - 1] - 0.5) / (two_way[i - 1] - two_way[i]) * (az[i] - az[i - 1])
    return float(half / math.sqrt(2.0 * math.log(2.0)))


def arm_factor(radar: Radar) -> float:
    """``2 w^2 k_arm``: how many times the arm's phase turn outdoes the classic glint."""
    w = beam_sigma_rad(radar.beam)
    k_arm = 4.0 * math.pi * float(radar.config.arm_m) / float(cfgmod.wavelength(radar.config))
    return 2.0 * w * w * k_arm


def angle_scale_deg(radar: Radar, lateral_m: ArrayLike, range_m: ArrayLike) -> np.ndarray:
    """The azimuth glint's scale (deg) of a body with an RMS spread ``lateral_m`` across the
    line of sight at ``range_m``: ``(lateral / range) sqrt(1 + arm_factor^2)``, times ``X``.

    Examples
    --------
    >>> from rotsim.signal import Radar
    >>> round(float(angle_scale_deg(Radar(), 0.05, 5.0)), 2)  # a body 5 cm across, at 5 m
    10.0
    """
    lateral = np.asarray(lateral_m, dtype=float)
    rng = np.asarray(range_m, dtype=float)
    if np.any(lateral < 0.0) or not np.all(np.isfinite(lateral)):
        raise ValueError(f"lateral_m is {lateral_m!r}, expected finite spreads >= 0")
    if np.any(rng <= 0.0) or np.any(np.isinf(rng)):
        raise ValueError(f"range_m is {range_m!r}, expected ranges > 0 (NaN gives NaN)")
    return np.degrees(lateral / rng * math.hypot(1.0, arm_factor(radar)))


def interval_halfwidth(
    sd: ArrayLike, scale: ArrayLike, level: float = 0.9, *, beam_sigma: float | None = None
) -> np.ndarray:
    """Half-width of the central ``level`` interval of ``N(0, sd^2) + scale X``.

    The noise's Gaussian convolved with the glint (``X`` of :func:`cdf`). ``X`` is a Gaussian
    of variance ``1 / (2 E)`` with ``E`` exponential (``|z|^2`` of the standard complex normal
    it is divided by), so the sum is Gaussian given ``E``: the coverage is a one-dimensional
    integral over ``E``'s probability, and the half-width is found by bisection. ``scale = 0``
    gives the Gaussian's ``z sd``, ``sd = 0`` the glint's ``scale quantile((1 + level) / 2)``.
    NaN where ``sd`` or ``scale`` is NaN.

    ``beam_sigma`` (the two-way beam's ``w``, in ``scale``'s unit): the glint's distribution
    where the beam bounds it instead, ``scale`` times the Monte Carlo table's quantiles at
    ``rho = scale / (2 w)`` (:func:`shift_levels`), which are ``X``'s as ``rho`` goes to 0.

    Examples
    --------
    >>> round(float(interval_halfwidth(1.0, 0.0)), 4)
    1.6449
    >>> round(float(interval_halfwidth(0.0, 1.0)), 4)
    2.0647
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level is {level!r}, expected a probability in (0, 1)")
    sd, scale = np.broadcast_arrays(np.asarray(sd, dtype=float), np.asarray(scale, dtype=float))
    if np.any(sd < 0.0) or np.any(scale < 0.0) or np.any(np.isinf(scale)):
        raise ValueError(f"sd is {sd!r} and scale {scale!r}: expected >= 0, scale finite")
    unknown = (np.isnan(sd) | np.isnan(scale)).ravel()
    s, g = np.where(unknown, 0.0, sd.ravel()), np.where(unknown, 0.0, scale.ravel())
    if beam_sigma is None:
        out = _mixture_halfwidth(s, g, level)
    elif math.isfinite(beam_sigma) and beam_sigma > 0.0:
        out = _table_halfwidth(s, g[:, None] * shift_levels(g / (2.0 * beam_sigma)), level)
    else:
        raise ValueError(f"beam_sigma is {beam_sigma!r}, expected a width > 0")
    out = np.where(np.isinf(s), np.inf, np.where(unknown, np.nan, out))
    return out.reshape(sd.shape)


def _mixture_halfwidth(s: np.ndarray, g: np.ndarray, level: float) -> np.ndarray:
    """The interval of noise ``N(0, s^2)`` plus ``g X``, ``X`` as a Gaussian scale mixture."""
    u = (np.arange(_GRID) + 0.5) / _GRID
    e = -np.log1p(-u)  # equal-probability draws of E
    var = s[:, None] ** 2 + g[:, None] ** 2 / (2.0 * e[None, :])
    root = np.sqrt(np.where(var > 0.0, var, 1.0))

    def covered(h: np.ndarray) -> np.ndarray:
        return (2.0 * special.ndtr(h[:, None] / root) - 1.0).mean(axis=1)

    tail = 1.0 - 0.25 * (1.0 - level)
    hi = _bisect(covered, level, float(special.ndtri(tail)) * s + g * float(quantile(tail)))
    exact = g * float(quantile(0.5 + 0.5 * level))  # sd = 0: X's own quantile
    return np.where(s > 0.0, hi, exact)


# --- the saturated regime: the shift when the beam bounds it, by Monte Carlo --------------

LEVELS = 400  # equal-probability levels of |shift| the table holds
_U = np.arange(-4.0, 4.0 + 1e-9, 0.02)  # boresight in units of w about the centre
_WINDOW = 1.5  # the fit's half-window, in w (``window_deg`` 20 over w 13.3 deg)
_STEP = 0.01  # the shift grid, in w


def shift_quantiles(
    rho: float, key, *, draws: int = 4000, scatterers: int = 32, chunk: int = 500
) -> np.ndarray:
    """Quantiles of ``|shift| / (2 rho w)`` at the :data:`LEVELS` mid-probabilities, by Monte
    Carlo, for bodies of ``scatterers`` equal scatterers with Gaussian azimuths and uniform
    phases, and the arm's phase rate ``rho = sigma_theta k_arm w`` (the classic term, 87 deg
    off it on this rotor, is left out).

    Each draw's noise-free magnitude profile across the sweep, ``exp(-u^2 / 4) |sum_i
    exp(i (psi_i + rho d_i u))|`` (``u`` the boresight in units of ``w``, the ``d_i``
    centred to mean 0 and RMS 1), is fitted as the fit does: least squares of a point's
    profile ``A exp(-(u - s)^2 / 4)`` over ``1.5 w`` about the profile's peak, on a grid of
    ``s`` with a parabola through the best three. As ``rho`` goes to 0 the quantiles go to
    ``|X|``'s; where ``rho`` nears 1 the beam bounds the shift and they fall under them.
    Draws come from ``fold_in(key, draw)``, so the table does not depend on ``chunk``.
    """
    if not rho > 0.0:
        raise ValueError(f"rho is {rho!r}, expected > 0")
    shifts = np.arange(-_WINDOW - 1.0, _WINDOW + 1.0 + 1e-9, _STEP)
    out = []
    for start in range(0, draws, chunk):
        idx = np.arange(start, min(start + chunk, draws))
        d, psi = (np.asarray(x, dtype=float) for x in _body_draws(key, idx, scatterers))
        d = d - d.mean(axis=1, keepdims=True)
        d = d / np.sqrt(np.mean(d * d, axis=1, keepdims=True))
        field = np.exp(1j * (psi[:, :, None] + rho * d[:, :, None] * _U[None, None, :])).sum(1)
        mag = np.exp(-0.25 * _U * _U)[None, :] * np.abs(field)
        peak = _U[np.argmax(mag, axis=1)]
        inside = np.abs(_U[None, :] - peak[:, None]) <= _WINDOW  # (draws, u)
        # a point's profile at each trial shift; A is linear, so the misfit is
        # sum m^2 - (sum m g)^2 / sum g^2: the best shift maximises the second term
        g = np.exp(-0.25 * (_U[None, :] - shifts[:, None]) ** 2)  # (shifts, u)
        mg = np.einsum("du,su->ds", mag * inside, g)
        gg = np.einsum("du,su->ds", inside.astype(float), g * g)
        score = mg * mg / gg
        j = np.clip(np.argmax(score, axis=1), 1, shifts.size - 2)
        r = np.arange(idx.size)
        y0, y1, y2 = score[r, j - 1], score[r, j], score[r, j + 1]
        den = y0 - 2.0 * y1 + y2
        frac = np.where(den < 0.0, 0.5 * (y0 - y2) / np.where(den < 0.0, den, -1.0), 0.0)
        out.append(shifts[j] + np.clip(frac, -1.0, 1.0) * _STEP)
    t = np.abs(np.concatenate(out)) / (2.0 * rho)
    return np.quantile(t, (np.arange(LEVELS) + 0.5) / LEVELS)


def _body_draws(key, idx: np.ndarray, scatterers: int):
    """Azimuth offsets and phases of draws ``idx``, each from ``fold_in(key, draw)``."""

    def one(i):
        kd, kp = jax.random.split(jax.random.fold_in(key, i))
        d = jax.random.normal(kd, (scatterers,))
        return d, jax.random.uniform(kp, (scatterers,), maxval=2.0 * math.pi)

    return jax.vmap(one)(jnp.asarray(idx))


@functools.cache
def _table() -> tuple[np.ndarray, np.ndarray]:
    """The Monte Carlo table (``rotsim/data/glint_table.json``) with ``X``'s own quantiles as
    its ``rho = 0`` row."""
    text = resources.files("rotsim").joinpath("data/glint_table.json").read_text()
    data = json.loads(text)
    rho = np.concatenate([[0.0], np.asarray(data["rho"], dtype=float)])
    mids = (np.arange(LEVELS) + 0.5) / LEVELS
    rows = np.asarray(data["abs_shift_over_2rho"], dtype=float)
    if rows.shape != (rho.size - 1, LEVELS):
        raise ValueError(f"glint_table.json holds {rows.shape} quantiles, expected {LEVELS} a row")
    return rho, np.vstack([quantile(0.5 + 0.5 * mids), rows])


def shift_levels(rho: ArrayLike) -> np.ndarray:
    """``|shift| / (2 rho w)`` at the :data:`LEVELS` mid-probabilities for each ``rho``: the
    table's rows interpolated linearly in ``rho``; beyond its last row the shift itself is
    held (the beam bounds it), so the ratio falls as ``1 / rho``."""
    r = np.asarray(rho, dtype=float).ravel()
    grid, rows = _table()
    inside = np.clip(r, 0.0, grid[-1])
    j = np.clip(np.searchsorted(grid, inside, side="right") - 1, 0, grid.size - 2)
    f = ((inside - grid[j]) / (grid[j + 1] - grid[j]))[:, None]
    out = (1.0 - f) * rows[j] + f * rows[j + 1]
    return out * np.where(r > grid[-1], grid[-1] / np.where(r > 0.0, r, 1.0), 1.0)[:, None]


def _table_halfwidth(s: np.ndarray, shifts: np.ndarray, level: float) -> np.ndarray:
    """The interval of noise ``N(0, s^2)`` plus a symmetric glint of equal-probability
    magnitudes ``shifts`` (one row a target), by bisection."""
    mids = (np.arange(LEVELS) + 0.5) / LEVELS
    alone = np.array([np.interp(level, mids, row) for row in shifts])  # s = 0
    s_safe = np.where(s > 0.0, s, 1.0)[:, None]

    def covered(h: np.ndarray) -> np.ndarray:
        hh = h[:, None]
        upper = special.ndtr((hh - shifts) / s_safe)
        return (upper - special.ndtr((-hh - shifts) / s_safe)).mean(axis=1)

    tail = 1.0 - 0.25 * (1.0 - level)
    hi = _bisect(covered, level, float(special.ndtri(tail)) * s + shifts.max(axis=1))
    return np.where(s > 0.0, hi, alone)


def _bisect(covered, level: float, upper: np.ndarray) -> np.ndarray:
    """The smallest half-width with ``covered(h) >= level``, per target, from ``[0, upper]``:
    ``upper`` is a bound (the noise and the glint each outside theirs with probability
    ``(1 - level) / 2``); 50 halvings."""
    lo = np.zeros(upper.shape)
    hi = np.where(np.isfinite(upper), upper, 0.0)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        inside = covered(mid) >= level
        hi = np.where(inside, mid, hi)
        lo = np.where(inside, lo, mid)
    return hi
