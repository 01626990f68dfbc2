"""The likelihood of a map's targets that the least-squares fit (:mod:`estimators.fit`) and the
posterior sampler (:mod:`estimators.posterior`) share: each target's window of the map
(:func:`~estimators.likelihood.cut_windows`), the targets summed in its model
(:func:`~estimators.likelihood.neighbour_table`), the model's mean and variance from the expected
map (:class:`~estimators.likelihood.Problem`, with the static background of
:class:`~estimators.likelihood.Background` and the leakage's cross term at its profiled phase,
:func:`~estimators.likelihood.profile_phase`) and the weights the residuals carry
(:func:`~estimators.likelihood.model_weights`). The model and its assumptions are described in
:mod:`estimators.fit`; the expected map in :mod:`rotsim.expected`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from rotsim import config as cfgmod
from rotsim import expected, geometry
from rotsim.signal import Radar

__all__ = [
    "DEAD_RCS_DB",
    "NEIGHBOURS",
    "PARAMS",
    "RCS_BOX_DB",
    "WALL",
    "Background",
    "Problem",
    "Windows",
    "angle_box",
    "beamwidth_deg",
    "bucket_size",
    "cut_windows",
    "leakage_coherent",
    "make_problem",
    "map_targets",
    "model_weights",
    "neighbour_table",
    "pad_targets",
    "profile_phase",
]

DEAD_RCS_DB = -200.0  # padding targets: no power to speak of
PARAMS = 4  # range, angle, rcs, log floor
NEIGHBOURS = 8  # targets summed in each window's model: its own and the 7 nearest
RCS_BOX_DB = (-80.0, 80.0)  # the RCS a fit may reach, and the posterior's prior
WALL = 100.0  # residual per degree (dB) a solve goes beyond its box: a wall for LM


@dataclass(frozen=True)
class Background:
    """A site's static returns, from a map of the site without targets
    (:func:`estimators.fit.site_background`).

    ``power``: the signal power per pixel (FFT counts^2, the leakage's taken out) whose
    expected map is the background map (:func:`rotsim.expected.power_from_map`); the fit adds
    it to every target's power (static returns and targets add in power, as the targets do).
    ``variance``: the variance of the background map's receivers' mean about that expectation,
    added to the model's: the background is itself one noisy sweep.
    ``offset``: the background map less the expected map of ``power`` (map units), added to
    the model's mean. It is 0 where the map inverts, and negative where the empty map's noise
    put it under the floor's mean: no power has so low a mean, so ``power`` is 0 there and
    the model, without the offset, would sit above the empty map by the noise's negative
    part (0.8 of its SD on average, over about half the map). That bias hid targets one SD
    over the floor (persons at 20 m): with the offset a target-free model is the empty map
    itself, as the matched filter's subtraction is.
    """

    power: np.ndarray  # (angle, range) of the mode's map
    variance: np.ndarray
    offset: np.ndarray


@dataclass(frozen=True)
class Windows:
    """Each target's window: frame and bin indices (fixed size), and the map there."""

    frames: np.ndarray  # (T, F)
    bins: np.ndarray  # (T, B)
    data: np.ndarray  # (T, F, B)


def cut_windows(data: np.ndarray, f0: np.ndarray, b0: np.ndarray, hf: int, hb: int) -> Windows:
    n_f, n_b = data.shape
    nf, nb = min(2 * hf + 1, n_f), min(2 * hb + 1, n_b)
    fs = np.clip(np.round(f0).astype(int) - hf, 0, n_f - nf)
    bs = np.clip(np.round(b0).astype(int) - hb, 0, n_b - nb)
    frames = fs[:, None] + np.arange(nf)[None, :]
    bins = bs[:, None] + np.arange(nb)[None, :]
    return Windows(frames, bins, data[frames[:, :, None], bins[:, None, :]])


def map_targets(theta: jax.Array) -> expected.MapTargets:
    return expected.MapTargets(range_m=theta[:, 0], angle_deg=theta[:, 1], rcs_dbsm=theta[:, 2])


class Problem(eqx.Module):
    """The pieces of the misfit that do not change during a solve."""

    radar: Radar
    mode: str = eqx.field(static=True)
    window_name: str = eqx.field(static=True)
    rx: int = eqx.field(static=True)
    # the site's static returns (signal power per pixel of the whole map, leakage apart), the
    # variance the background map's own noise adds to the model there and the offset of the
    # map under the floor (see Background; zeros without one: make_problem)
    background: jax.Array
    background_var: jax.Array
    background_offset: jax.Array
    # the radar's floor and leakage on the map's bins, computed once, not in every residual
    constants: expected.MapConstants
    # the box of angle_box(): beyond it, outside its window (window_box) or above
    # RCS_BOX_DB a solve meets a wall. A target far outside, seen through the beam's
    # Gaussian tail or beyond the map's last bin with an enormous RCS, is a smooth ramp
    # that can soak up a misfit: solves once walked to 338 deg and 292 dBsm, and to 26.8 m
    # (the map's edge) and 80 dBsm, and their range side lobes drowned the other targets
    angle_lo: float = eqx.field(static=True)
    angle_hi: float = eqx.field(static=True)
    # each target's echo and the leakage's side lobe added coherently, the phase profiled
    # (coherent_mean): maps without a window from the IF or a radar (leakage_coherent)
    coherent: bool = eqx.field(static=True, default=False)

    def window_model(self, theta, log_floor, frames, bins, nb):
        """Model mean and variance of the receivers' mean map in one window, from the targets
        ``nb`` (the window's own target and its nearest neighbours)."""
        power = self.window_power(theta[nb], frames, bins)
        mean, var = self.from_power(power, log_floor, frames, bins)
        return mean, var + self.background_var[frames[:, None], bins[None, :]]

    def window_power(self, theta, frames, bins, leakage=True):
        """Signal power of targets ``theta`` (rows of range, angle, RCS) in one window, with
        ``leakage`` also the leakage's and the static background's."""
        power = expected.signal_power(
            self.radar,
            map_targets(theta),
            mode=self.mode,
            window_name=self.window_name,
            frames=frames,
            bins=bins,
            leakage=False,
        )
        if leakage:
            power = power + self.constants.leakage[bins][None, :]
            power = power + self.background[frames[:, None], bins[None, :]]
        return power

    def from_power(self, power, log_floor, frames, bins):
        """Mean and variance of the receivers' mean map from a window's signal power (the
        mean with the background's offset)."""
        m = expected.map_from_power(
            self.radar,
            power,
            mode=self.mode,
            window_name=self.window_name,
            floor_scale=jnp.exp(log_floor),
            bins=bins,
            constants=self.constants,
        )
        return m.mean + self.background_offset[frames[:, None], bins[None, :]], m.variance / self.rx

    def coherent_mean(self, power, row, log_floor, frames, bins, data, weight):
        """The window's model mean from its signal ``power``, with the cross term of target
        ``row`` (range, angle, RCS) and the leakage's side lobe at the phase that fits
        ``data`` best (:func:`rotsim.expected.leakage_cross`; without ``coherent`` the power
        sum alone).

        The phase is the sweep's draw, so it is profiled, not a parameter: the term is
        ``u . (X, Y)`` with ``u = (cos psi, sin psi)``. With the mean linear in ``u`` the
        misfit is ``const - 2 h.u + u.G.u``, minimised along the circle
        (:func:`profile_phase`); its gradient is the implicit one, so LM and the covariance
        see the profiled misfit (variable projection). The amplitude is the model's, not
        free: a free one (``|u| <= 1``) soaks up other misfits."""

        def mean_of(p):
            return self.from_power(p, log_floor, frames, bins)[0]

        if not self.coherent:
            return mean_of(power)
        mean0, slope = jax.jvp(mean_of, (power,), (jnp.ones_like(power),))  # pixelwise
        xy = expected.leakage_cross(
            self.radar,
            map_targets(row[None]),
            mode=self.mode,
            window_name=self.window_name,
            frames=frames,
            bins=bins,
            constants=self.constants,
        )[:, 0]
        a = ((slope * weight)[None] * xy).reshape(2, -1)
        r = ((data - mean0) * weight).ravel()
        g, h = a @ a.T, a @ r
        u = profile_phase(g, h)
        return mean_of(jnp.maximum(power + u[0] * xy[0] + u[1] * xy[1], 0.0))

    def residuals(self, free, args):
        """Weighted residuals of target ``t``'s window with only its parameters free, and the
        wall's three beyond its box (:meth:`beyond`)."""
        _, _, frames, bins, _, _, _ = args
        wall = WALL * self.beyond(free, frames, bins)
        return jnp.concatenate([self.data_residuals(free, args), wall])

    def data_residuals(self, free, args):
        """The window's weighted residuals alone: what the covariance is made of (the wall
        is a bound, not a measurement)."""
        theta, t, frames, bins, nb, data, weight = args
        th = theta.at[t, :3].set(free[:3])
        mean = self.fitted_mean(th, t, free[3], frames, bins, nb, data, weight)
        return ((data - mean) * weight).ravel()

    def fitted_mean(self, theta, t, log_floor, frames, bins, nb, data, weight):
        """The mean of target ``t``'s window (its neighbours ``nb``) fitted to ``data``: the
        targets' power with t's leakage cross term at its profiled phase."""
        power = self.window_power(theta[nb], frames, bins)
        return self.coherent_mean(power, theta[t], log_floor, frames, bins, data, weight)

    def beyond(self, free, frames, bins):
        """How far ``free`` lies outside its window's box: range bins, degrees, dB (0 inside)."""
        (r_lo, r_hi), (a_lo, a_hi) = self.window_box(frames, bins)
        dr = cfgmod.range_bin(self.radar.config)
        rng, angle, rcs = free[0], free[1], free[2]
        return jnp.stack(
            [
                (jnp.maximum(rng - r_hi, 0.0) + jnp.maximum(r_lo - rng, 0.0)) / dr,
                jnp.maximum(angle - a_hi, 0.0) + jnp.maximum(a_lo - angle, 0.0),
                jnp.maximum(rcs - RCS_BOX_DB[1], 0.0),
            ]
        )

    def window_box(self, frames, bins):
        """Where a solve in this window may go: the window's range bins, and its angles
        widened by a quarter of its span on each side, within angle_box() (a solve that
        ends on its edge is ``bounded``)."""
        cfg = self.radar.config
        _, fft_bins = expected.map_bins(cfg, self.mode, bins)
        dr = cfgmod.range_bin(cfg)
        ang = geometry.frame_centre_boresight_deg(cfg)[frames]
        a0, a1 = jnp.min(ang), jnp.max(ang)
        slack = 0.25 * (a1 - a0)
        return (
            (jnp.min(fft_bins) * dr, jnp.max(fft_bins) * dr),
            (jnp.maximum(a0 - slack, self.angle_lo), jnp.minimum(a1 + slack, self.angle_hi)),
        )

    def weights(self, theta, log_floor, frames, bins, nb, mismatch):
        _, var = self.window_model(theta, log_floor, frames, bins, nb)
        live = var > 0
        return jnp.where(live, 1.0 / jnp.sqrt(jnp.where(live, var, 1.0) + mismatch), 0.0)


def profile_phase(g: jax.Array, h: jax.Array, steps: int = 6) -> jax.Array:
    """The ``u = (cos psi, sin psi)`` minimising ``-2 h.u + u.G.u`` (G 2x2): Newton's method
    on the circle from ``psi = atan2(h)`` (the minimum when G is isotropic), each step at most
    0.5 rad. The iterates carry no gradient and one last step does: at a minimum its gradient
    is the implicit function's."""
    g0, h0 = jax.lax.stop_gradient(g), jax.lax.stop_gradient(h)
    # a safeguard's size, without gradient (sqrt's is infinite at no signal)
    scale = jnp.abs(g0[0, 0]) + jnp.abs(g0[1, 1]) + jnp.sqrt(h0[0] ** 2 + h0[1] ** 2) + 1e-30

    def step(psi, g, h):
        c, s = jnp.cos(psi), jnp.sin(psi)
        c2, s2 = jnp.cos(2.0 * psi), jnp.sin(2.0 * psi)
        d = g[1, 1] - g[0, 0]
        q1 = 2.0 * (s * h[0] - c * h[1]) + d * s2 + 2.0 * g[0, 1] * c2
        q2 = 2.0 * (c * h[0] + s * h[1]) + 2.0 * d * c2 - 4.0 * g[0, 1] * s2
        # a curvature under 5% of the scale (a maximum, an inflexion) takes a gradient step
        return psi - jnp.clip(q1 / jnp.maximum(q2, 0.05 * scale), -0.5, 0.5)

    psi = jnp.arctan2(h0[1], h0[0])
    psi = jax.lax.fori_loop(0, steps, lambda _, p: step(p, g0, h0), psi)
    psi = step(psi, g, h)
    return jnp.stack([jnp.cos(psi), jnp.sin(psi)])


def leakage_coherent(ds: xr.Dataset) -> bool:
    """Whether the map's echoes beat with the leakage's side lobe: maps without a window
    (reference, magnitude) from the IF simulator or a real radar. The map-domain simulator
    (:mod:`rotsim.mapsim`, config ``simulator`` ``map-domain``) adds the two in power unless
    it drew them with ``leakage='coherent'`` (config ``leakage``), and the Hann window of
    ``calibrated`` puts the side lobe 113 dB down."""
    if str(ds.attrs.get("mode")) == "calibrated":
        return False
    try:
        config = json.loads(ds.attrs["config"])
    except (KeyError, TypeError, json.JSONDecodeError):
        config = {}
    if not isinstance(config, dict) or config.get("simulator") != "map-domain":
        return True
    return config.get("leakage") == "coherent"


def beamwidth_deg(radar: Radar) -> float:
    """The beam's azimuth HPBW (45 deg for a beam that does not say)."""
    hpbw = getattr(radar.beam, "hpbw_az_deg", None)
    return float(hpbw) if hpbw is not None else 45.0


def angle_box(radar: Radar) -> tuple[float, float]:
    """Where a target's azimuth may be: the sweep widened by one beamwidth on each side (a
    target just outside is still seen through the beam)."""
    cfg = radar.config
    lo = float(cfg.start_deg) - beamwidth_deg(radar)
    return lo, float(cfg.start_deg) + float(cfg.fov_deg) + beamwidth_deg(radar)


def make_problem(
    radar,
    mode,
    window_name,
    rx,
    background: Background | None,
    shape: tuple[int, int],
    coherent: bool = False,
) -> Problem:
    """The misfit's fixed pieces for a map of ``shape`` (angle, range), with the static
    ``background`` when there is one; without, a background of zeros: one pytree structure,
    so a fit with and one without a background share their compiled solvers. ``coherent``:
    the map's echoes beat with the leakage's side lobe (:func:`leakage_coherent`)."""
    if background is None:
        zeros = np.zeros(shape, np.float32)
        background = Background(zeros, zeros, zeros)
    angle_lo, angle_hi = angle_box(radar)
    return Problem(
        angle_lo=angle_lo,
        angle_hi=angle_hi,
        radar=radar,
        mode=mode,
        window_name=window_name,
        rx=rx,
        background=jnp.asarray(background.power, jnp.float32),
        background_var=jnp.asarray(background.variance, jnp.float32),
        background_offset=jnp.asarray(background.offset, jnp.float32),
        coherent=coherent,
        constants=expected.map_constants(radar, mode, window_name),
    )


@eqx.filter_jit
def model_weights(problem, theta, log_floor, win_f, win_b, win_n, mismatch):
    mismatch = jnp.broadcast_to(mismatch, (theta.shape[0],))
    return jax.vmap(
        lambda t: problem.weights(theta, log_floor[t], win_f[t], win_b[t], win_n[t], mismatch[t])
    )(jnp.arange(theta.shape[0]))


def bucket_size(n: int) -> int:
    return max(4, 1 << max(0, math.ceil(math.log2(max(n, 1)))))


def pad_targets(theta: np.ndarray, n: int) -> np.ndarray:
    out = np.tile(np.array([[10.0, -1e3, DEAD_RCS_DB]]), (n, 1))
    out[: len(theta)] = theta
    return out


def neighbour_table(theta: np.ndarray, real: np.ndarray, window_m: float, window_deg: float):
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
