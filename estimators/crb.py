"""The Cramer-Rao bound of range and angle from the expected map's Fisher information.

:func:`cramer_rao` bounds each target's range, angle and RCS SDs for any configuration and SNR
from the Fisher information of the map's pixels (:func:`rotsim.expected.expected_map`: Gaussian
with the model's mean and variance). The same model bounds detection: :func:`deflection` gives
each target's deflection, the mean of the best statistic for it, and
:func:`detection_probability` the chance that one sweep shows a Swerling-faded target at a
threshold. The derivation and the references are documented in :doc:`/estimators/uncertainty`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy import integrate, special

from rotsim import expected
from rotsim.signal import Radar
from rotsim.targets import SWERLING, Scatterers

__all__ = ["cramer_rao", "deflection", "detection_probability"]


def cramer_rao(
    radar: Radar,
    targets: expected.MapTargets,
    *,
    mode: str = "reference",
    rx: int | None = None,
    floor_scale: float = 1.0,
) -> dict[str, np.ndarray]:
    """Cramer-Rao bounds of every target's range (m), angle (deg) and RCS (dB).

    Parameters
    ----------
    radar : Radar
        Configuration, beam, leakage and noise.
    targets : MapTargets
        The targets (point targets: extents are held fixed).
    mode : str
        Map mode, as :func:`rotsim.expected.expected_map`.
    rx : int, optional
        Receivers averaged (default: the configuration's).
    floor_scale : float
        Multiplies the noise floor (the fitted floor of a real map).

    Returns
    -------
    dict
        ``range_m``, ``angle_deg``, ``rcs_db``: the bounds on each target's SD, shape
        (targets,); ``fisher``: the (3 T, 3 T) information matrix.

    Examples
    --------
    >>> from rotsim.config import RadarConfig
    >>> radar = Radar(config=RadarConfig(frames=200, fov_deg=90.0, chirps=32))
    >>> b = cramer_rao(radar, expected.MapTargets(range_m=10.1, angle_deg=45.0, rcs_dbsm=0.0))
    >>> bool(b["range_m"][0] < 0.01), bool(b["angle_deg"][0] < 1.0)
    (True, True)
    """
    n_rx = radar.config.rx if rx is None else int(rx)
    if n_rx < 1:
        raise ValueError(f"rx is {rx!r}, expected an integer >= 1")
    t = targets.count
    theta0 = jnp.stack(
        [
            jnp.broadcast_to(targets.range_m, (t,)),
            jnp.broadcast_to(targets.angle_deg, (t,)),
            jnp.broadcast_to(targets.rcs_dbsm, (t,)),
        ],
        axis=1,
    )

    def model(theta):
        m = expected.expected_map(
            radar,
            expected.MapTargets(
                range_m=theta[:, 0],
                angle_deg=theta[:, 1],
                rcs_dbsm=theta[:, 2],
                range_extent_m=targets.range_extent_m,
                angle_extent_deg=targets.angle_extent_deg,
            ),
            mode=mode,
            floor_scale=floor_scale,
        )
        return m.mean.ravel(), m.variance.ravel() / n_rx

    mean, var = model(theta0)
    jm, jv = jax.jacfwd(model)(theta0)
    live = np.asarray(var) > 0
    jm = np.asarray(jm, dtype=np.float64).reshape(mean.size, -1)[live]
    jv = np.asarray(jv, dtype=np.float64).reshape(mean.size, -1)[live]
    v = np.asarray(var, dtype=np.float64)[live]
    fisher = (jm / v[:, None]).T @ jm + (jv / (2 * v[:, None] ** 2)).T @ jv
    cov = np.linalg.inv(fisher)
    sd = np.sqrt(np.diag(cov)).reshape(t, 3)
    return {"range_m": sd[:, 0], "angle_deg": sd[:, 1], "rcs_db": sd[:, 2], "fisher": fisher}


def deflection(
    radar: Radar,
    targets: Sequence[Scatterers],
    *,
    mode: str = "reference",
    window_name: str = "hann",
    rx: int | None = None,
    floor_scale: float = 1.0,
    background: bool = False,
) -> np.ndarray:
    """Each target's deflection ``sqrt(sum (m - m0)^2 / v0)`` on the expected map of all.

    Parameters
    ----------
    radar : Radar
        Configuration, beam, leakage and noise.
    targets : sequence of Scatterers
        One scatterer set per target (:func:`rotsim.targets.scene_scatterers` of each body,
        or :func:`rotsim.expected.scatterers` of points), at their mean RCS.
    mode, window_name : str
        Map mode and window, as :func:`rotsim.expected.expected_map`.
    rx : int, optional
        Receivers averaged (default: the configuration's).
    floor_scale : float
        Multiplies the noise floor.
    background : bool
        The map is compared with an empty-site map of its own noise (``--background``): the
        variance doubles, the deflection falls by sqrt(2).

    Returns
    -------
    numpy.ndarray
        Shape (targets,).

    Examples
    --------
    >>> from rotsim.config import RadarConfig
    >>> radar = Radar(config=RadarConfig(frames=200, fov_deg=90.0, chirps=16))
    >>> pt = expected.scatterers(radar.config, expected.MapTargets(12.0, 45.0, rcs_dbsm=0.0))
    >>> d = deflection(radar, [pt])
    >>> bool(d[0] > 5.0), bool(deflection(radar, [pt], background=True)[0] < d[0])
    (True, True)
    """
    n_rx = radar.config.rx if rx is None else int(rx)
    if n_rx < 1:
        raise ValueError(f"rx is {rx!r}, expected an integer >= 1")
    if len(targets) == 0:
        return np.zeros(0)
    powers = [
        np.asarray(
            expected.scatterer_power(radar, t, mode=mode, window_name=window_name, leakage=False),
            dtype=np.float64,
        )
        for t in targets
    ]
    leak = np.asarray(expected.map_leakage_power(radar, mode, window_name), np.float64)[None, :]
    total = leak + sum(powers)

    def moments(signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = expected.map_from_power(
            radar, jnp.asarray(signal), mode=mode, window_name=window_name, floor_scale=floor_scale
        )
        var = np.asarray(m.variance, dtype=np.float64) / n_rx * (2.0 if background else 1.0)
        return np.asarray(m.mean, dtype=np.float64), var

    mean, _ = moments(total)
    out = np.zeros(len(powers))
    for i, p in enumerate(powers):
        m0, v0 = moments(total - p)
        live = v0 > 0
        out[i] = math.sqrt(float(np.sum((mean - m0)[live] ** 2 / v0[live])))
    return out


def _power_density(swerling: int):
    """Density of a Swerling case's power factor (mean 1)."""
    if swerling == 1:
        return lambda x: math.exp(-x)
    return lambda x: 4.0 * x * math.exp(-2.0 * x)  # III: Gamma(2) / 2


def detection_probability(d: object, *, z: float = 5.0, swerling: int = 0) -> np.ndarray:
    """Probability that a target of deflection ``d`` reaches ``z`` on one map.

    The statistic is normal with unit variance about ``d X``; ``X`` is 1 (Swerling 0) or the
    sweep's power factor, Exp(1) (I: the body's power, :func:`rotsim.signal.scatterer_gains`)
    or Gamma(2)/2 (III: the factor its scatterers share, :func:`rotsim.signal.swerling_factors`).
    The mean grows with ``X`` as the power does at low SNR, where the probability is decided.

    Examples
    --------
    >>> p = detection_probability([5.0, 20.0], z=5.0, swerling=1)
    >>> [round(float(v), 3) for v in p]
    [0.375, 0.78]
    """
    if swerling not in SWERLING:
        raise ValueError(f"swerling is {swerling!r}, expected one of {SWERLING}")
    if isinstance(z, bool) or not isinstance(z, (int, float)) or not math.isfinite(z):
        raise ValueError(f"z is {z!r}, expected a finite threshold")
    arr = np.asarray(d, dtype=np.float64)
    if np.any(~np.isfinite(arr) | (arr < 0)):
        raise ValueError(f"d holds {arr[~np.isfinite(arr) | (arr < 0)][:3]}, expected >= 0")
    if swerling == 0:
        return special.ndtr(arr - z)
    density = _power_density(swerling)
    out = [
        integrate.quad(lambda x, di=di: special.ndtr(di * x - z) * density(x), 0.0, np.inf)[0]
        for di in arr.ravel()
    ]
    return np.asarray(out).reshape(arr.shape)
