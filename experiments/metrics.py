"""Matching estimates to truth, and the statistics of Gupta et al. (Electronics 2021), Section 5.

Positions are (range_m, angle_deg) pairs: an (n, 2) array-like, or a DataFrame with columns
``range_m`` and ``angle_deg`` (such as :func:`estimators.cfar.detect_cfar` returns).

* :func:`match` pairs estimates with truth by a gated Hungarian assignment;
* :func:`bland_altman` computes the paper's equations 18-23 (PC, Bias, SD, LOA, AL, BAR);
* :func:`angle_error_bins` counts angle errors in the paper's bins (<3, 3-6, 6-10, >10 deg);
* :func:`gospa` is the generalised optimal sub-pattern assignment metric (Rahmathullah,
  Garcia-Fernandez and Svensson, FUSION 2017) with its localisation / missed / false parts;
* :func:`detection_summary` gives the detection rate and false alarms per case.

Distances. The range and angle errors are made unitless by a scale, metres and degrees per
unit: ``d = sqrt((dr / scale_m)**2 + (da / scale_deg)**2)``. Angle differences are plain
differences for a 0-180 degree sweep; ``wrap=360`` takes them modulo 360 into [-180, 180) for
360-degree scans.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from numbers import Real
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

__all__ = [
    "ANGLE_BINS",
    "angle_error_bins",
    "bland_altman",
    "bland_altman_ratio",
    "detection_summary",
    "gospa",
    "limits_of_agreement",
    "match",
    "normalised_distance",
    "paired",
]

ANGLE_BINS = ("<3", "3-6", "6-10", ">10")
"""Keys of :func:`angle_error_bins`: [0, 3), [3, 6), [6, 10] and (10, inf) degrees."""

Z95 = 1.96
"""The paper's (and Bland and Altman's) factor for the 95 % limits of agreement."""


def _points(name: str, xy: object) -> np.ndarray:
    if isinstance(xy, pd.DataFrame):
        missing = [c for c in ("range_m", "angle_deg") if c not in xy.columns]
        if missing:
            raise ValueError(f"{name} is a DataFrame without column(s) {missing}")
        arr = xy[["range_m", "angle_deg"]].to_numpy(dtype=np.float64)
    else:
        arr = np.asarray(xy, dtype=np.float64)
        if arr.size == 0:
            arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(
            f"{name} must be an (n, 2) array of (range_m, angle_deg) or a DataFrame with "
            f"those columns; got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has {int(np.sum(~np.isfinite(arr)))} non-finite values")
    return arr


def _positive(name: str, value: object) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, Real)
        or not math.isfinite(float(value))
        or float(value) <= 0
    ):
        raise ValueError(f"{name} must be a finite number > 0; got {value!r}")
    return float(value)


def _scale(scale: object) -> tuple[float, float]:
    if not isinstance(scale, tuple | list) or len(scale) != 2:
        raise ValueError(f"scale must be a pair (metres, degrees) per unit distance; got {scale!r}")
    return _positive("scale[0] (metres)", scale[0]), _positive("scale[1] (degrees)", scale[1])


def _wrap(wrap: object) -> float | None:
    return None if wrap is None else _positive("wrap", wrap)


def normalised_distance(
    a_xy: object,
    b_xy: object,
    *,
    scale: tuple[float, float] = (2.0, 15.0),
    wrap: float | None = None,
) -> np.ndarray:
    """Pairwise unitless distances ``sqrt((dr/scale_m)**2 + (da/scale_deg)**2)``, (n_a, n_b).

    Examples
    --------
    >>> normalised_distance([[10.0, 50.0]], [[11.2, 59.0]], scale=(2.0, 15.0))
    array([[0.84852814]])
    >>> normalised_distance([[10.0, 359.0]], [[10.0, 1.0]], scale=(1.0, 1.0), wrap=360)
    array([[2.]])
    """
    a, b = _points("a_xy", a_xy), _points("b_xy", b_xy)
    s_m, s_deg = _scale(scale)
    period = _wrap(wrap)
    dr = a[:, None, 0] - b[None, :, 0]
    da = a[:, None, 1] - b[None, :, 1]
    if period is not None:
        da = np.mod(da + period / 2.0, period) - period / 2.0
    return np.hypot(dr / s_m, da / s_deg)


def match(
    truth_xy: object,
    est_xy: object,
    *,
    gate_m: float = 2.0,
    gate_deg: float = 15.0,
    scale: tuple[float, float] | None = None,
    wrap: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gated optimal one-to-one assignment of estimates to true targets.

    Parameters
    ----------
    truth_xy, est_xy : array_like (n, 2) or DataFrame
        True and estimated (range_m, angle_deg).
    gate_m, gate_deg : float
        The gate: a pair is admissible when ``sqrt((dr/gate_m)**2 + (da/gate_deg)**2) <= 1``
        (an ellipse); pairs outside it are never matched.
    scale : (float, float), optional
        Metres and degrees per unit of the assignment cost; default ``(gate_m, gate_deg)``, the
        gate's own normalisation.
    wrap : float, optional
        Period of the angle (360 for full scans); default: no wrapping (0-180 sweeps).

    Returns
    -------
    pairs : numpy.ndarray of int, shape (k, 2)
        (truth index, estimate index) of the matched pairs, sorted by truth index.
    unmatched_truth, unmatched_est : numpy.ndarray of int
        Indices left unmatched (misses, false alarms).

    Notes
    -----
    The Hungarian algorithm (:func:`scipy.optimize.linear_sum_assignment`) runs on the cost
    matrix with every inadmissible pair priced above the sum of all admissible costs. The result
    has the largest possible number of admissible pairs and, among those, the least total
    cost: the global optimum, which a greedy nearest-first matching can miss.

    Examples
    --------
    >>> pairs, miss, false = match([[10, 50], [20, 100]], [[10.5, 52], [5, 150]])
    >>> pairs.tolist(), miss.tolist(), false.tolist()
    ([[0, 0]], [1], [1])
    """
    t, e = _points("truth_xy", truth_xy), _points("est_xy", est_xy)
    g_m, g_deg = _positive("gate_m", gate_m), _positive("gate_deg", gate_deg)
    s = (g_m, g_deg) if scale is None else _scale(scale)
    gate_d = normalised_distance(t, e, scale=(g_m, g_deg), wrap=wrap)
    cost = normalised_distance(t, e, scale=s, wrap=wrap)
    ok = gate_d <= 1.0
    empty = np.zeros((0, 2), dtype=np.int64)
    if not ok.any():
        return empty, np.arange(len(t)), np.arange(len(e))
    big = 2.0 * (float(cost[ok].sum()) + 1.0)
    rows, cols = linear_sum_assignment(np.where(ok, cost, big))
    keep = ok[rows, cols]
    pairs = np.stack([rows[keep], cols[keep]], axis=1).astype(np.int64)
    pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
    unmatched_t = np.setdiff1d(np.arange(len(t)), pairs[:, 0])
    unmatched_e = np.setdiff1d(np.arange(len(e)), pairs[:, 1])
    return pairs, unmatched_t, unmatched_e


def paired(truth_xy: object, est_xy: object, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The matched rows: (truth (k, 2), estimates (k, 2)) for :func:`bland_altman` per column.

    Examples
    --------
    >>> t, e = paired([[1, 2], [3, 4]], [[3.5, 4.5]], np.array([[1, 0]]))
    >>> t.tolist(), e.tolist()
    ([[3.0, 4.0]], [[3.5, 4.5]])
    """
    t, e = _points("truth_xy", truth_xy), _points("est_xy", est_xy)
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return t[pr[:, 0]], e[pr[:, 1]]


def limits_of_agreement(bias: float, sd: float) -> tuple[float, float]:
    """Eq. 21: (Bias + 1.96 SD, Bias - 1.96 SD)."""
    return bias + Z95 * sd, bias - Z95 * sd


def bland_altman_ratio(sd: float, al: float) -> float:
    """Eq. 23: BAR = 1.96 SD / AL (``nan`` when AL is 0)."""
    return Z95 * sd / al if al != 0 else math.nan


def bland_altman(x_true: object, y_est: object) -> dict[str, float]:
    """The paper's agreement statistics between true values x and estimates y (eqs. 18-23).

    Parameters
    ----------
    x_true, y_est : array_like, 1-D, same length N
        Paired true and estimated values (e.g. ranges, or angles).

    Returns
    -------
    dict
        ``N``; ``PC`` (eq. 18, Pearson's correlation; ``nan`` if x or y is constant);
        ``Bias`` = mean(y - x) (eq. 19); ``SD`` = the standard deviation of y - x with N - 1
        (eq. 20); ``LOA_upper``, ``LOA_lower`` = Bias +- 1.96 SD (eq. 21); ``AL`` =
        mean((x + y) / 2) (eq. 22, its positive value); ``BAR`` = 1.96 SD / AL (eq. 23).
        The paper rates agreement good for BAR < 0.1, moderate for 0.1 < BAR <= 0.2.
        Undefined values are ``nan``, without an error, so a detector that matched too little
        still gets a row: with N = 1 the SD, LOA, BAR and PC; with N = 0 everything but N.

    Examples
    --------
    >>> s = bland_altman([1.0, 2.0, 3.0, 4.0], [1.5, 2.0, 3.5, 4.0])
    >>> s["Bias"], round(s["SD"], 4), s["AL"]
    (0.25, 0.2887, 2.625)
    """
    x = np.asarray(x_true, dtype=np.float64)
    y = np.asarray(y_est, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1 or x.shape != y.shape:
        raise ValueError(
            f"x_true and y_est must be 1-D of the same length; got shapes {x.shape}, {y.shape}"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("x_true and y_est must be finite")
    n = x.size
    if n == 0:
        keys = ("PC", "Bias", "SD", "LOA_upper", "LOA_lower", "AL", "BAR")
        return {"N": 0.0, **dict.fromkeys(keys, math.nan)}
    dx, dy = x - x.mean(), y - y.mean()
    denom = math.sqrt(float(np.sum(dx**2)) * float(np.sum(dy**2)))
    pc = float(np.sum(dx * dy)) / denom if denom > 0 else math.nan
    diff = y - x
    bias = float(np.sum(diff)) / n
    sd = math.sqrt(float(np.sum((diff - bias) ** 2)) / (n - 1)) if n > 1 else math.nan
    upper, lower = limits_of_agreement(bias, sd)
    al = float(np.sum((y + x) / 2.0)) / n
    return {
        "N": float(n),
        "PC": pc,
        "Bias": bias,
        "SD": sd,
        "LOA_upper": upper,
        "LOA_lower": lower,
        "AL": al,
        "BAR": bland_altman_ratio(sd, al),
    }


def angle_error_bins(err_deg: object) -> dict[str, int]:
    """Count angle errors in the paper's bins, by absolute value.

    The bins are ``"<3"``: [0, 3), ``"3-6"``: [3, 6), ``"6-10"``: [6, 10] and ``">10"``:
    (10, inf) degrees, so every error falls in exactly one and ``">10"`` means strictly more
    than 10, as the paper writes it.

    Examples
    --------
    >>> angle_error_bins([0.5, -3.0, 6.0, 10.0, -10.5])
    {'<3': 1, '3-6': 1, '6-10': 2, '>10': 1}
    """
    e = np.abs(np.asarray(err_deg, dtype=np.float64).ravel())
    if not np.all(np.isfinite(e)):
        raise ValueError(f"err_deg has {int(np.sum(~np.isfinite(e)))} non-finite values")
    return {
        "<3": int(np.sum(e < 3.0)),
        "3-6": int(np.sum((e >= 3.0) & (e < 6.0))),
        "6-10": int(np.sum((e >= 6.0) & (e <= 10.0))),
        ">10": int(np.sum(e > 10.0)),
    }


def gospa(
    truth_xy: object,
    est_xy: object,
    *,
    c: float = 1.0,
    p: float = 2.0,
    alpha: float = 2.0,
    scale: tuple[float, float] = (2.0, 15.0),
    wrap: float | None = None,
) -> dict[str, float]:
    """The GOSPA metric between the true and the estimated sets of positions.

    With ``m = min(|X|, |Y|)`` and ``n = max(|X|, |Y|)``,
    ``GOSPA = (min over assignments of sum min(d, c)**p + c**p / alpha * (n - m)) ** (1/p)``
    on the normalised distance ``d`` of :func:`normalised_distance` (``scale`` metres and
    degrees per unit). For ``alpha = 2`` it is
    ``(localisation + missed + false) ** (1/p)``: the sum of ``d**p`` over assigned pairs with
    ``d < c``, plus ``c**p / 2`` per missed target and per false estimate.

    Parameters
    ----------
    truth_xy, est_xy : array_like (n, 2) or DataFrame
        True and estimated (range_m, angle_deg).
    c : float
        Cut-off distance (unitless), > 0.
    p : float
        Order, >= 1.
    alpha : float
        In (0, 2]; 2 gives the decomposition.
    scale : (float, float)
        Metres and degrees per unit distance.
    wrap : float, optional
        Angle period (360 for full scans).

    Returns
    -------
    dict
        ``total`` (the metric); ``localisation``, ``missed``, ``false`` (the p-th-power parts,
        summing to ``total**p``; ``missed`` and ``false`` are ``nan`` unless ``alpha == 2``);
        ``n_assigned`` (pairs with d < c), ``n_missed``, ``n_false``.

    Examples
    --------
    >>> g = gospa([[10, 50], [20, 100]], [[10.4, 53], [5, 150]])  # d = 0.2828, 1 miss, 1 false
    >>> round(g["total"], 6), round(g["localisation"], 6), g["missed"], g["false"]
    (1.03923, 0.08, 0.5, 0.5)
    """
    t, e = _points("truth_xy", truth_xy), _points("est_xy", est_xy)
    c = _positive("c", c)
    p = _positive("p", p)
    if p < 1:
        raise ValueError(f"p must be >= 1; got {p!r}")
    alpha = _positive("alpha", alpha)
    if alpha > 2:
        raise ValueError(f"alpha must be in (0, 2]; got {alpha!r}")
    d = normalised_distance(t, e, scale=scale, wrap=wrap)
    loc = 0.0
    n_assigned = 0
    m_card = min(len(t), len(e))
    if m_card:
        cost = np.minimum(d, c) ** p
        rows, cols = linear_sum_assignment(cost)
        dd = d[rows, cols]
        close = dd < c
        n_assigned = int(np.sum(close))
        loc = float(np.sum(dd[close] ** p))
        cutoff_pairs = m_card - n_assigned  # assigned at distance >= c: cost c**p each
    else:
        cutoff_pairs = 0
    n_missed = len(t) - n_assigned
    n_false = len(e) - n_assigned
    total_p = loc + cutoff_pairs * c**p + c**p / alpha * abs(len(t) - len(e))
    if alpha == 2.0:
        missed, false = c**p / 2.0 * n_missed, c**p / 2.0 * n_false
    else:
        missed = false = math.nan
    return {
        "total": total_p ** (1.0 / p),
        "localisation": loc,
        "missed": missed,
        "false": false,
        "n_assigned": float(n_assigned),
        "n_missed": float(n_missed),
        "n_false": float(n_false),
    }


def detection_summary(
    cases: Mapping[Any, tuple[object, object]] | Iterable[tuple[object, object]],
    *,
    gate_m: float = 2.0,
    gate_deg: float = 15.0,
    wrap: float | None = None,
) -> dict[str, Any]:
    """Detection rate and false alarms over cases (scenes), each a (truth_xy, est_xy) pair.

    Each case is matched with :func:`match` (same gate and ``wrap``). A matched truth is
    detected, an unmatched truth missed, an unmatched estimate a false alarm.

    Returns
    -------
    dict
        ``per_case``: DataFrame, one row per case (``case``, ``n_truth``, ``n_est``,
        ``n_detected``, ``n_missed``, ``n_false``, ``detection_rate``: nan for a case without
        targets); ``n_cases``, ``n_truth``, ``n_detected``, ``n_false``; ``detection_rate``:
        detected / true targets over all cases (nan without targets);
        ``false_alarms_per_case``: false alarms / cases.

    Examples
    --------
    >>> s = detection_summary({"a": ([[5, 30]], [[5.2, 31], [9, 140]]), "b": ([[7, 60]], [])})
    >>> s["detection_rate"], s["false_alarms_per_case"]
    (0.5, 0.5)
    """
    items = list(cases.items()) if isinstance(cases, Mapping) else list(enumerate(cases))
    rows = []
    for key, case in items:
        if not isinstance(case, tuple | list) or len(case) != 2:
            raise ValueError(f"case {key!r} must be a pair (truth_xy, est_xy)")
        truth, est = case
        pairs, miss, false = match(truth, est, gate_m=gate_m, gate_deg=gate_deg, wrap=wrap)
        n_truth = len(pairs) + len(miss)
        rows.append(
            {
                "case": key,
                "n_truth": n_truth,
                "n_est": len(pairs) + len(false),
                "n_detected": len(pairs),
                "n_missed": len(miss),
                "n_false": len(false),
                "detection_rate": len(pairs) / n_truth if n_truth else math.nan,
            }
        )
    columns = ["case", "n_truth", "n_est", "n_detected", "n_missed", "n_false", "detection_rate"]
    per_case = pd.DataFrame(rows, columns=columns)
    n_truth = sum(int(r["n_truth"]) for r in rows)
    n_det = sum(int(r["n_detected"]) for r in rows)
    n_false = sum(int(r["n_false"]) for r in rows)
    n_cases = len(items)
    return {
        "per_case": per_case,
        "n_cases": n_cases,
        "n_truth": n_truth,
        "n_detected": n_det,
        "n_false": n_false,
        "detection_rate": n_det / n_truth if n_truth else math.nan,
        "false_alarms_per_case": n_false / n_cases if n_cases else math.nan,
    }
