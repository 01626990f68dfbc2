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
Gaussians, and a beam-shaped fit peaks where the profile's log-slope is cancelled by the
beam's, at ``theta_c + w^2 d ln|Z|^2 / d phi``. That shift is

    ``scale * X``, ``scale = sigma_theta sqrt(1 + (2 w^2 k_arm)^2)``,

with ``sigma_theta`` the bodies' power-weighted RMS azimuth spread and ``X`` the real part of
the ratio of two independent standard complex normals: density ``(1 + x^2)^(-3/2) / 2``, a
Student t with 2 degrees of freedom over ``sqrt 2``, median ``|X|`` 0.577, 90% of ``|X|``
under 2.065, infinite variance. With the arm at zero this is the classic glint (the apparent
azimuth off the centre by ``X`` times the body's spread); on this rotor (0.05 m arm, 77 GHz,
44 deg beam) the arm multiplies it by about 17. Along range the same argument with the range
response in place of the beam gives ``sigma_r X`` (no arm term: the arm moves every
scatterer's range alike).

Assumptions, and where they fail: small shifts (``sigma_theta k_arm w`` well under 1; where
it nears 1 the beam bounds the shift and the tails are lighter than ``X``'s), and a body of
many comparable scatterers (one dominant scatterer, as a car's specular face, glints less).
Both make the intervals of :func:`interval_halfwidth` conservative, not narrow.
"""

from __future__ import annotations

import dataclasses
import math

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


def interval_halfwidth(sd: ArrayLike, scale: ArrayLike, level: float = 0.9) -> np.ndarray:
    """Half-width of the central ``level`` interval of ``N(0, sd^2) + scale X``.

    The noise's Gaussian convolved with the glint (``X`` of :func:`cdf`). ``X`` is a Gaussian
    of variance ``1 / (2 E)`` with ``E`` exponential (``|z|^2`` of the standard complex normal
    it is divided by), so the sum is Gaussian given ``E``: the coverage is a one-dimensional
    integral over ``E``'s probability, and the half-width is found by bisection. ``scale = 0``
    gives the Gaussian's ``z sd``, ``sd = 0`` the glint's ``scale quantile((1 + level) / 2)``.
    NaN where ``sd`` or ``scale`` is NaN.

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
    s = np.where(np.isinf(s), np.inf, s)
    u = (np.arange(_GRID) + 0.5) / _GRID
    e = -np.log1p(-u)  # equal-probability draws of E
    var = s[:, None] ** 2 + g[:, None] ** 2 / (2.0 * e[None, :])
    root = np.sqrt(np.where(var > 0.0, var, 1.0))

    def covered(h: np.ndarray) -> np.ndarray:
        return (2.0 * special.ndtr(h[:, None] / root) - 1.0).mean(axis=1)

    # an upper bound: the noise and the glint each outside theirs with (1 - level) / 2
    tail = 1.0 - 0.25 * (1.0 - level)
    lo = np.zeros(s.shape)
    hi = float(special.ndtri(tail)) * s + g * float(quantile(tail))
    hi = np.where(np.isfinite(hi), hi, 0.0)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        inside = covered(mid) >= level
        hi = np.where(inside, mid, hi)
        lo = np.where(inside, lo, mid)
    exact = g * float(quantile(0.5 + 0.5 * level))  # sd = 0: X's own quantile
    out = np.where(s > 0.0, hi, exact)
    out = np.where(np.isinf(s), np.inf, np.where(unknown, np.nan, out))
    return out.reshape(sd.shape)
