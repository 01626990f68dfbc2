"""Detections refined by the fit or the posterior, in the detectors' table form.

:func:`detect_refined` is what ``rotsim estimate --method fit|posterior`` and ``rotsim table3
--method fit|posterior`` run: the union of the morphological and CFAR detections refined by
:func:`estimators.fit.fit_map`, and for ``posterior`` sampled by
:func:`estimators.posterior.sample_posterior`. ``range_m`` is the slant range from the antenna
and ``angle_deg`` the azimuth, physical (what ``true_measurable_*`` holds), not the authors'
axis labels. ``range_lo``/``range_hi`` and ``angle_lo``/``angle_hi`` are 90% intervals: the
Gauss-Newton +-1.645 SD for ``fit``, highest-density intervals for ``posterior``.
"""

from __future__ import annotations

import jax
import numpy as np
import pandas as pd
import xarray as xr

from estimators.fit import INTERVAL_COLUMNS, fit_map
from rotsim.signal import Radar

__all__ = ["REFINED_COLUMNS", "detect_refined"]

REFINED_COLUMNS = [
    "range_m",
    "angle_deg",
    "rcs_dbsm",
    *INTERVAL_COLUMNS,
    "chi2_dof",
    "result",
    "result_name",
    "fit_ok",
]
Z90 = 1.6448536269514722  # the standard normal's 95th percentile


def detect_refined(
    ds: xr.Dataset,
    *,
    method: str = "fit",
    radar: Radar | None = None,
    key: jax.Array | None = None,
    detections: pd.DataFrame | None = None,
    corner: int | None = None,
    corner_path=None,
    background: xr.Dataset | None = None,
) -> pd.DataFrame:
    """Refine the detections of a map with ``method`` 'fit' or 'posterior'.

    ``corner``/``corner_path``: with the posterior, write the corner plot of detection
    ``corner`` (0-based row of the table) to ``corner_path``. ``background``: a map of the
    site without targets, held in the model (:func:`estimators.fit.fit_map`).

    Returns a table with :data:`REFINED_COLUMNS` (posterior runs add ``tau``, ``acceptance``
    and ``ess``); a map without targets gives an empty table.
    """
    if method not in ("fit", "posterior"):
        raise ValueError(f"method is {method!r}, expected 'fit' or 'posterior'")
    sol = fit_map(ds, detections, radar=radar, background=background)
    table = sol.to_frame()
    out = pd.DataFrame(
        {
            "range_m": table["range_m"],
            "angle_deg": table["angle_deg"],
            "rcs_dbsm": table["rcs_dbsm"],
            "range_sd": table["range_sd"],
            "angle_sd": table["angle_sd"],
            "range_lo": table["range_m"] - Z90 * table["range_sd"],
            "range_hi": table["range_m"] + Z90 * table["range_sd"],
            "angle_lo": table["angle_deg"] - Z90 * table["angle_sd"],
            "angle_hi": table["angle_deg"] + Z90 * table["angle_sd"],
            "chi2_dof": table["chi2_dof"],
            "result": table["result"],
            "result_name": table["result_name"],
            "fit_ok": table["fit_ok"],
        },
        columns=REFINED_COLUMNS,
    )
    if method == "fit" or sol.count == 0:
        return out
    from estimators.posterior import sample_posterior

    if corner is not None and not 0 <= corner < sol.count:
        raise ValueError(f"corner is {corner}, expected a detection 0 <= corner < {sol.count}")
    solution = sample_posterior(ds, sol, radar=radar, key=key)
    if corner is not None and corner_path is not None:
        from estimators.posterior import corner_plot

        corner_plot(solution, corner, corner_path)
    post = solution.to_frame()
    for col in ("range_m", "angle_deg", "rcs_dbsm", "range_sd", "angle_sd"):
        out[col] = post[col].to_numpy()
    for col in ("range_lo", "range_hi", "angle_lo", "angle_hi", "tau", "acceptance", "ess"):
        out[col] = post[col].to_numpy()
    return out.astype({"fit_ok": bool}).reset_index(drop=True).pipe(_finite_sd)


def _finite_sd(df: pd.DataFrame) -> pd.DataFrame:
    for col in ("range_sd", "angle_sd"):
        df[col] = np.where(np.isfinite(df[col]), df[col], np.nan)
    return df
