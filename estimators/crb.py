"""The Cramer-Rao bound of range and angle from the expected map's Fisher information.

A map pixel (the receivers' mean of one frame's chirp mean) is, by the central limit theorem
over chirps, Gaussian with the model's mean ``m(theta)`` and variance ``v(theta)``
(:func:`rotsim.expected.expected_map`). Pixels are independent (independent noise per frame,
bin and receiver), so the Fisher information of all targets' (range, angle, RCS) is

    F = sum over pixels of  dm/dtheta dm/dtheta^T / v  +  dv/dtheta dv/dtheta^T / (2 v^2),

the second term the information in the variance (small: v changes little with a target). The
bound on each parameter's SD is ``sqrt((F^-1)_ii)``: it depends on the configuration (chirp
slope and samples through the range bin, frames and FoV through the angle bin, beamwidth), the
target's RCS and range (SNR), and the other targets nearby.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rotsim import expected
from rotsim.signal import Radar

__all__ = ["cramer_rao"]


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
