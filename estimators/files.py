"""Detection on a file: a map.nc or a figure image in, detections.csv and a PNG out.

:func:`detect_file` is what ``rotsim estimate`` runs: it reads the file, runs the method
through :func:`estimators.detect` (the methods are :mod:`estimators.registry`'s, their table
:mod:`estimators.interface`'s schema) and writes the table and the map with the detections
marked. Its checks name the command line's options, as the command reports them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from estimators import registry
from estimators.interface import detect
from estimators.registry import Image
from rotsim.atomic import atomic_path
from rotsim.glint import Spread

__all__ = ["DEFAULT", "IMAGE_SUFFIXES", "detect_file"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: An option left at the method's own default.
DEFAULT = "default"  # an option left at the method's own default (the best known setting)


def _takes(method: str, kind: str, option: str) -> bool:
    """Whether ``method``'s function for ``kind`` takes ``option``."""
    return registry.get(method).takes(option, (kind,))


def _on_maps(method: str, option: str) -> bool:
    """Whether ``method`` takes ``option`` on a map (with or without profiles)."""
    return registry.get(method).takes(option)


def _names(methods: Sequence[str]) -> str:
    return ", ".join(methods[:-1]) + f" or {methods[-1]}" if len(methods) > 1 else methods[0]


def detect_file(
    source: str | os.PathLike[str],
    out_csv: str | os.PathLike[str],
    *,
    method: str = "morph",
    range_extent: Sequence[float] | None = None,
    angle_extent: Sequence[float] | None = None,
    known_count: int | None = None,
    value_range: Sequence[float] | None = None,
    corner: int | None = None,
    background: str | os.PathLike[str] | None = None,
    glint: Spread | None | Literal["default"] = DEFAULT,
    leakage: str = DEFAULT,
    coherent_options: dict | None = None,
) -> dict[str, Path]:
    """Detect targets on a map.nc or a figure image; write detections.csv and a PNG beside it.

    Parameters
    ----------
    source : str or path
        A map (``.nc``, :func:`rotsim.dataset.save_map`) or an image (PNG, JPEG).
    out_csv : str or path
        The table (:mod:`estimators.interface`'s schema); the PNG goes beside it.
    method : str
        One of :func:`estimators.registry.names` (default ``morph``).
    range_extent, angle_extent : (float, float), optional
        An image's range at its plot box's left/right edges and angle at its top/bottom.
    known_count : int, optional
        morph (and the local fits on images): keep this many objects.
    value_range : (float, float), optional
        An image's colour bar's bottom and top values (dB): the fits on images need them.
    corner : int, optional
        With the posterior on a map: also write a corner plot of that detection (0-based).
    background : str or path, optional
        A map.nc of the same site without targets, made with the same sweep: CFAR and the
        matched filter subtract it, the fits hold it in their model.
    glint : rotsim.glint.Spread, None or "default"
        The fits' prior on the bodies' size on maps: ``"default"`` the method's (the
        person's, :data:`rotsim.glint.PERSON`), None none.
    leakage : str
        The fits on maps: ``coherent`` or ``power``; ``"default"`` the method's (coherent).
    coherent_options : dict, optional
        ``pfa``, ``merge_m`` for ``coherent``.

    Returns
    -------
    dict of str to Path
        ``detections`` (the CSV), ``png`` and, with ``corner``, ``corner``.

    Raises
    ------
    FileNotFoundError
        ``source`` (or ``background``) does not exist.
    rotsim.dataset.MapFileError
        A map.nc that is not readable NetCDF or not a valid map, cells that are not finite
        numbers included (:func:`rotsim.dataset.load_map`: the file and the field).
    rotsim.io.figure.FigureError
        An image that is not a readable figure (:func:`rotsim.io.figure.read_figure`).
    ValueError
        Options that do not fit the method or the input.

    Nothing is written for an input refused. A map without targets yields an empty table, not
    an error.
    """
    from rotsim.dataset import load_map
    from rotsim.render import render_figure

    src, out = Path(source), Path(out_csv)
    m = registry.get(method)
    if not src.is_file():
        raise FileNotFoundError(f"input {str(src)!r} does not exist")
    suffix = src.suffix.lower()
    kind = "image" if suffix in IMAGE_SUFFIXES else "map"
    fits = [
        n for n in registry.names() if _takes(n, "map", "glint") or _takes(n, "profiles", "glint")
    ]
    if corner is not None and not _takes(method, "map", "corner"):
        raise ValueError(f"--corner needs --method posterior (got --method {method})")
    if corner is not None and suffix != ".nc":
        raise ValueError(
            f"--corner is for maps (.nc): {src.name}'s posterior is the local model's, with no "
            "corner plot yet"
        )
    for option, value in (("glint", glint), ("leakage", leakage)):
        if value != DEFAULT and (suffix != ".nc" or not _on_maps(method, option)):
            fits = [n for n in registry.names() if _on_maps(n, option)]
            raise ValueError(
                f"--{option} is for maps (.nc) with --method {_names(fits)} (got {src.name} "
                f"with --method {method})"
            )
    if coherent_options and not _takes(method, "profiles", "pfa"):
        given = ", ".join(f"--{k.replace('_', '-')}" for k in coherent_options)
        raise ValueError(f"{given}: for --method coherent only (got --method {method})")
    if "profiles" in m.routes and suffix != ".nc":
        raise ValueError(
            f"--method {method} is for maps (.nc) with complex profiles (`rotsim process "
            f"--profiles` or `rotsim simulate --profiles`): {src.name} is an image, with no phase"
        )
    if "image" not in m.routes and suffix != ".nc":
        raise ValueError(
            f"--method {method} is for maps (.nc): its template is the stored radar's response, "
            f"and {src.name} is an image with no radar configuration"
        )
    options: dict[str, Any] = {}
    if background is not None:
        if suffix != ".nc" or not _on_maps(method, "background"):
            takes = [n for n in registry.names() if _on_maps(n, "background")]
            raise ValueError(
                f"--background is for maps (.nc) with --method {', '.join(takes[:-1])} or "
                f"{takes[-1]} (got {src.name} with --method {method}): the paper's method "
                "has no such step"
            )
        options["background"] = load_map(background)
    paths: dict[str, Path] = {}
    if kind == "image" and "value_range" in getattr(m.routes.get("image"), "needs", ()):
        if value_range is None:
            raise ValueError(
                f"--method {method} on an image fits dB values: give --value-range V0 V1 (the "
                f"colour bar's bottom and top values of {src.name})"
            )
    if kind == "image":
        if range_extent is None or angle_extent is None:
            raise ValueError(
                f"{src.name} is an image: give --range-extent R0 R1 and --angle-extent A0 A1 "
                "(the values at the left/right and top/bottom edges of its plot box)"
            )
        image = Image.of(src, range_extent, angle_extent, value_range)
        ds = image.to_map()
        data: Any = image
        if _takes(method, "image", "known_count"):
            options["known_count"] = known_count
    elif suffix == ".nc":
        ds = data = load_map(src)
        if _takes(method, "map", "known_count"):
            options["known_count"] = known_count
        if corner is not None:
            corner_png = out.with_name(f"{out.stem}_corner{corner}.png")
            options.update(corner=corner, corner_path=corner_png)
            paths["corner"] = corner_png
        if glint != DEFAULT:
            options["glint"] = glint
        if leakage != DEFAULT:
            options["leakage"] = leakage
        options.update(coherent_options or {})
    else:
        raise ValueError(
            f"input {src.name!r} has suffix {suffix!r}: expected a map (.nc) or an image "
            f"({', '.join(IMAGE_SUFFIXES)})"
        )
    det = detect(data, method, **options)
    with atomic_path(out) as tmp:
        det.to_csv(tmp, index=False)
    marks = [
        (float(r), float(a), f"{i + 1}")
        for i, (r, a) in enumerate(zip(det["range_m"], det["angle_deg"], strict=True))
    ]
    png = render_figure(
        ds, out.with_suffix(".png"), title=f"{method}: {len(det)} detections", annotate=marks
    )
    return {"detections": out, "png": png, **paths}
