"""Polar scans of another rotating radar (RADIATE's Navtech, read from the shared data folder)
and the rotated-box matching of detections."""

from __future__ import annotations

import numpy as np
import pytest

from rotsim.io.navtech import (
    NAVTECH_RANGE_M,
    RadiateBox,
    inside_box,
    read_polar_scan,
    read_radiate_boxes,
)


def test_scan_has_its_own_axes(shared_data):
    ds = read_polar_scan(shared_data / "radiate-fog_6_0" / "Navtech_Polar" / "000001.png")
    assert ds["intensity"].shape == (1, 400, 576)
    assert ds.attrs["mode"] == "scan"
    np.testing.assert_allclose(ds["angle_deg"].values[[0, 1, -1]], [0.0, 0.9, 359.1])
    np.testing.assert_allclose(ds["range_m"].values[[1, -1]], [0.173611, 575 * 0.173611])
    with pytest.raises(ValueError, match="azimuth_deg is -1"):
        read_polar_scan(
            shared_data / "radiate-fog_6_0" / "Navtech_Polar" / "000001.png", azimuth_deg=-1
        )


def test_frame_one_boxes_where_the_readme_puts_them(shared_data):
    boxes = read_radiate_boxes(shared_data / "radiate-fog_6_0" / "annotations.json", 1)
    where = {b.class_name: (b.range_m, b.azimuth_deg) for b in boxes}
    assert where["bus"] == pytest.approx((68.0, 6.0), abs=0.1)
    assert where["car"] == pytest.approx((70.3, 3.1), abs=0.1)
    with pytest.raises(ValueError, match="frame is 0"):
        read_radiate_boxes(shared_data / "radiate-fog_6_0" / "annotations.json", 0)


def _corners(b: RadiateBox) -> np.ndarray:
    """The box's corners as the RADIATE SDK draws them: turned by -rotation about the centre."""
    th = np.radians(-b.rotation_deg)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    pts = np.array(
        [
            [b.x_px, b.y_px],
            [b.x_px + b.w_px, b.y_px],
            [b.x_px + b.w_px, b.y_px + b.h_px],
            [b.x_px, b.y_px + b.h_px],
        ]
    )
    c = np.array([b.x_px + b.w_px / 2, b.y_px + b.h_px / 2])
    return (pts - c) @ rot.T + c


def _polar(px: np.ndarray) -> tuple[float, float]:
    x = (px[0] - 576) * NAVTECH_RANGE_M
    y = (576 - px[1]) * NAVTECH_RANGE_M
    return float(np.hypot(x, y)), float(np.degrees(np.arctan2(x, y)) % 360)


@pytest.mark.parametrize("rotation", [0.0, 30.0, 177.7])
def test_inside_box_grows_every_side_by_the_margin(rotation):
    b = RadiateBox(1, "car", 600.0, 150.0, 17.0, 29.0, rotation)
    k = _corners(b)
    centre = k.mean(axis=0)
    assert inside_box(b, *_polar(centre))
    for i in range(4):  # out through the middle of every edge, along its outward normal
        mid = 0.5 * (k[i] + k[(i + 1) % 4])
        out = (mid - centre) / np.linalg.norm(mid - centre)
        near = mid + out * 0.9 / NAVTECH_RANGE_M
        far = mid + out * 1.1 / NAVTECH_RANGE_M
        assert inside_box(b, *_polar(near), margin_m=1.0)
        assert not inside_box(b, *_polar(far), margin_m=1.0)
        assert not inside_box(b, *_polar(near), margin_m=0.0)
