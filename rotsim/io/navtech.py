"""Scans of other rotating FMCW radars: polar images with their own range and azimuth spacing.

:func:`read_polar_scan` turns a polar scan image (one axis range bins, the other azimuth bins, as
a Navtech CTS350-X writes them: uint8, log-scaled by the sensor) into a map Dataset in ``scan``
mode with the scan's own axes: nothing here assumes the paper's 0.195 m bins or 180-degree sweep.
A 360-degree scan wraps at 0/360: pass ``circular_angle=True`` to the detectors.

The RADIATE annotations (:func:`read_radiate_boxes`) are rotated boxes in the 1152 x 1152
Cartesian image (0.173611 m per pixel, the radar at pixel (576, 576), x right, y down, azimuth
clockwise from straight ahead): ``position = [x, y, w, h]`` (the top-left corner and size of the
unrotated box) and ``rotation`` in degrees, the corners turned about the box centre by
``-rotation`` (as the RADIATE SDK draws them). :func:`inside_box` tests a detection (range,
azimuth) against such a box grown by a margin.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rotsim.dataset import make_map

__all__ = [
    "NAVTECH_AZIMUTH_DEG",
    "NAVTECH_RANGE_M",
    "RadiateBox",
    "inside_box",
    "read_polar_scan",
    "read_radiate_boxes",
]

NAVTECH_RANGE_M = 0.173611  # m per range bin (and per Cartesian pixel)
NAVTECH_AZIMUTH_DEG = 0.9  # deg per azimuth bin (400 per turn)
CARTESIAN_CENTRE_PX = 576.0


def read_polar_scan(
    path: str | os.PathLike[str],
    *,
    range_m: float = NAVTECH_RANGE_M,
    azimuth_deg: float = NAVTECH_AZIMUTH_DEG,
    range_axis: int = 0,
    db_per_count: float = 1.0,
):
    """A polar scan image as a map Dataset (mode ``scan``, quantity ``power`` in dB).

    Parameters
    ----------
    path : path to a greyscale image (PNG), e.g. RADIATE's ``Navtech_Polar/000001.png``.
    range_m, azimuth_deg : float
        Range and azimuth spacing of its bins (Navtech CTS350-X: 0.173611 m, 0.9 deg).
    range_axis : int
        The image axis that holds range (0 for Navtech: 576 rows of range, 400 columns of
        azimuth).
    db_per_count : float
        dB per image count. The sensor log-scales its FFT power to uint8 and the files do not
        say by how much: 1 dB per count is assumed unless given (it changes only how the
        detectors turn dB into power, not where peaks are).
    """
    from skimage import io as skio

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"scan image {str(p)!r} does not exist")
    for name, v in (
        ("range_m", range_m),
        ("azimuth_deg", azimuth_deg),
        ("db_per_count", db_per_count),
    ):
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{name} is {v!r}, expected a positive spacing")
    if range_axis not in (0, 1):
        raise ValueError(f"range_axis is {range_axis!r}, expected 0 or 1")
    img = np.asarray(skio.imread(p))
    if img.ndim != 2:
        raise ValueError(
            f"{p}: the scan image has shape {img.shape}; expected a 2-D greyscale image "
            "(range x azimuth)"
        )
    polar = img if range_axis == 1 else img.T  # (azimuth, range), the paper's layout
    n_az, n_r = polar.shape
    turn = n_az * azimuth_deg
    return make_map(
        polar[None].astype(np.float64) * db_per_count,
        np.arange(n_az) * azimuth_deg,
        np.arange(n_r) * range_m,
        mode="scan",
        quantity="power",
        db=True,
        config={
            "source": str(p),
            "range_bin_m": range_m,
            "azimuth_bin_deg": azimuth_deg,
            "turn_deg": turn,
            "db_per_count": db_per_count,
            "circular": bool(abs(turn - 360.0) < azimuth_deg),
        },
    )


@dataclass(frozen=True)
class RadiateBox:
    """One labelled object in one frame, in metres (centre) and pixels (the box)."""

    object_id: int
    class_name: str
    x_px: float
    y_px: float
    w_px: float
    h_px: float
    rotation_deg: float

    @property
    def centre_xy_m(self) -> tuple[float, float]:
        """(X right, Y forward) of the box centre, m."""
        cx, cy = self.x_px + self.w_px / 2, self.y_px + self.h_px / 2
        return (
            (cx - CARTESIAN_CENTRE_PX) * NAVTECH_RANGE_M,
            (CARTESIAN_CENTRE_PX - cy) * NAVTECH_RANGE_M,
        )

    @property
    def range_m(self) -> float:
        return float(np.hypot(*self.centre_xy_m))

    @property
    def azimuth_deg(self) -> float:
        x, y = self.centre_xy_m
        return float(np.degrees(np.arctan2(x, y)) % 360.0)


def read_radiate_boxes(path: str | os.PathLike[str], frame: int) -> list[RadiateBox]:
    """The boxes of RADIATE frame ``frame`` (1-based, as the image names): entry ``frame - 1``
    of each object's ``bboxes``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"annotations {str(p)!r} do not exist")
    if isinstance(frame, bool) or not isinstance(frame, int) or frame < 1:
        raise ValueError(f"frame is {frame!r}, expected a 1-based frame number")
    objects = json.loads(p.read_text())
    out = []
    for obj in objects:
        boxes = obj.get("bboxes", [])
        if frame - 1 >= len(boxes):
            raise ValueError(
                f"frame {frame} is past object {obj.get('id')}'s {len(boxes)} annotated frames"
            )
        b = boxes[frame - 1]
        if not b:
            continue
        x, y, w, h = (float(v) for v in b["position"])
        out.append(
            RadiateBox(int(obj["id"]), str(obj["class_name"]), x, y, w, h, float(b["rotation"]))
        )
    return out


def inside_box(box: RadiateBox, range_m, azimuth_deg, *, margin_m: float = 1.0) -> np.ndarray:
    """Whether detections at (range, azimuth clockwise from ahead) fall inside ``box`` grown
    by ``margin_m`` on every side."""
    r = np.asarray(range_m, dtype=float)
    a = np.radians(np.asarray(azimuth_deg, dtype=float))
    px = CARTESIAN_CENTRE_PX + r * np.sin(a) / NAVTECH_RANGE_M
    py = CARTESIAN_CENTRE_PX - r * np.cos(a) / NAVTECH_RANGE_M
    cx, cy = box.x_px + box.w_px / 2, box.y_px + box.h_px / 2
    # the corners are the box turned by theta = -rotation about its centre; undo it
    th = np.radians(-box.rotation_deg)
    dx, dy = px - cx, py - cy
    u = np.cos(th) * dx + np.sin(th) * dy
    v = -np.sin(th) * dx + np.cos(th) * dy
    g = margin_m / NAVTECH_RANGE_M
    return (np.abs(u) <= box.w_px / 2 + g) & (np.abs(v) <= box.h_px / 2 + g)
