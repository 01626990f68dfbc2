"""Builders shared by the tests: radars without clutter, the small configurations and scenes
several test files use, and whole-sweep IF of point targets. Test files import from here (and
from ``numpy_reference``), never from one another."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from rotsim import expected, maps, mapsim, signal
from rotsim.beam import GaussianBeam
from rotsim.config import RadarConfig, range_bin
from rotsim.targets import PointTarget, scene_scatterers

# a 60-deg sweep at the paper's angular step (0.225 deg per frame) and 16 chirps a frame: the
# focus and coherent tests' sweep
SECTOR_CFG = RadarConfig(start_deg=60.0, fov_deg=60.0, frames=267, chirps=16)
# the fit's sweep and scene (test_fit, test_posterior, test_cli): four point targets, slant
# range (m), azimuth (deg), RCS (dBsm), one at the sweep's 0-degree edge; ranges 0.3-0.5 bin
# off a whole bin: on a bin (8.0 m is 40.96 bins) a rectangular-window map's mean changes only
# to second order with range, the misfit is flat there and the Gauss-Newton covariance
# understates the error (seen: 5.4 sigma at 9.0 m, 46.08 bins)
FIT_CFG = RadarConfig(frames=160, fov_deg=72.0, chirps=16)
FIT_TRUTH = np.array(
    [
        [8.1, 15.0, -5.0],
        [12.2, 40.0, 0.0],
        [6.5, 60.0, -5.0],
        [9.1, 0.0, 0.0],
    ]
)


def quiet_radar(cfg: RadarConfig, *, hpbw: float = 30.0, noise: bool = False) -> signal.Radar:
    """A radar without clutter and leakage, and without noise unless asked."""
    return signal.Radar(
        config=cfg,
        beam=GaussianBeam(hpbw_az_deg=hpbw),
        leakage=signal.Leakage(power_dbm=-np.inf),
        clutter=signal.no_clutter(),
        noise=signal.ThermalNoise() if noise else signal.NoNoise(),
    )


def no_clutter_radar(cfg: RadarConfig | None = None) -> signal.Radar:
    """The default radar (fitted beam, leakage, noise) on ``cfg`` (Table 1's by default) with
    the clutter switched off."""
    return signal.Radar(config=RadarConfig() if cfg is None else cfg, clutter=signal.no_clutter())


def sector_radar(*, clutter: bool = True) -> signal.Radar:
    """The default radar on :data:`SECTOR_CFG`, with its clutter or without."""
    radar = signal.with_config(signal.Radar(), SECTOR_CFG)
    return radar if clutter else eqx.tree_at(lambda r: r.clutter, radar, signal.no_clutter())


def profile_map(radar, targets, key, *, noise_key=None, empty=False):
    """The IF simulator's map of ``targets`` with its complex profiles; ``empty``: the same
    site (its clutter and leakage) with the targets silenced; ``noise_key``: the noise's own
    key (default: drawn from ``key``)."""
    scat = scene_scatterers(targets)
    if empty:
        scat = signal.silenced(scat)
    chunks = signal.simulate(radar, scat, key, noise_key=noise_key)
    return maps.range_angle_map(chunks, radar.config, profiles=True)


def model_map(seed: int) -> tuple:
    """The fit's scene (:data:`FIT_TRUTH` on :data:`FIT_CFG`): four receivers' reference maps,
    the expected map plus Gaussian noise of its variance; and the radar."""
    radar = signal.Radar(config=FIT_CFG)
    targets = expected.MapTargets(
        range_m=FIT_TRUTH[:, 0], angle_deg=FIT_TRUTH[:, 1], rcs_dbsm=FIT_TRUTH[:, 2]
    )
    return mapsim.sample_map(radar, targets, jax.random.key(seed)), radar


def to_labels(ds, phys):
    """Physical (slant range, azimuth) to a :func:`model_map` map's own axis labels, as a
    detector reports."""
    pr, pa = expected.physical_axes(FIT_CFG, "reference")
    b = np.interp(phys[:, 0], pr, np.arange(pr.size))
    f = np.interp(phys[:, 1], pa, np.arange(pa.size))
    return np.stack(
        [
            np.interp(b, np.arange(pr.size), ds["range_m"].values),
            np.interp(f, np.arange(pa.size), ds["angle_deg"].values),
        ],
        axis=1,
    )


def point_if(radar, targets, *, seed=0, adc=False, chunk=4, frames=None) -> np.ndarray:
    """Whole-sweep IF of point targets, (frames, chirps, rx, samples)."""
    scat = scene_scatterers(list(targets))
    parts = [
        x
        for _, x in signal.simulate(
            radar, scat, jax.random.key(seed), chunk=chunk, adc=adc, frames=frames
        )
    ]
    return np.concatenate(parts)


def on_bin(cfg: RadarConfig, k: int) -> float:
    """Slant range (m) whose beat frequency is exactly FFT bin k."""
    return k * float(range_bin(cfg))


__all__ = [
    "FIT_CFG",
    "FIT_TRUTH",
    "SECTOR_CFG",
    "PointTarget",
    "model_map",
    "no_clutter_radar",
    "on_bin",
    "point_if",
    "profile_map",
    "quiet_radar",
    "sector_radar",
    "to_labels",
]
