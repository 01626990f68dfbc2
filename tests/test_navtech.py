"""Polar scans of another rotating radar (RADIATE's Navtech, read from the shared data folder)
and the rotated-box matching of detections."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rotsim.io.navtech import (
    NAVTECH_RANGE_M,
    RadiateBox,
    ScanError,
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


def test_damaged_scans_are_scan_errors(tmp_path, shared_data):
    """Regression (tests/test_properties_files.py): read through skimage/imageio, random bytes
    raised imageio's DeprecationWarning of its DICOM plugin (an error under the tests), a PNG
    with a bad IHDR checksum a SyntaxError, a truncated one an OSError naming no file, and each
    left the file open (ResourceWarning)."""
    data = (shared_data / "radiate-fog_6_0" / "Navtech_Polar" / "000001.png").read_bytes()
    flipped = bytearray(data)
    flipped[20] ^= 1  # inside IHDR: its CRC no longer matches
    for name, content in [
        ("random.png", bytes(range(256)) * 3),
        ("ihdr.png", bytes(flipped)),
        ("cut.png", data[: len(data) // 2]),
    ]:
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(ScanError, match=f"{name}.*not a readable image"):
            read_polar_scan(path)


def test_bad_annotations_name_the_file_and_key(tmp_path):
    """Regression (tests/test_properties_files.py): these raised KeyError, TypeError,
    AttributeError or OverflowError, or a ValueError naming no file, or were taken silently
    (NaN and True as coordinates)."""
    path = tmp_path / "annotations.json"
    box = {"position": [1.0, 2.0, 3.0, 4.0], "rotation": 0.0}
    car = {"id": 1, "class_name": "car"}
    cases = [
        ({"id": 1}, r"the top level is a JSON dict"),
        ([{"class_name": "car", "bboxes": [box]}], r"\[0\] has no key 'id'"),
        ([{**car, "id": None, "bboxes": [box]}], r'\[0\]\["id"\] is None'),
        ([{**car, "bboxes": [{"position": [1, 2, 3, 4]}]}], r"has no key 'rotation'"),
        ([{**car, "bboxes": [{**box, "position": [1, 2]}]}], r'\["position"\] is \[1, 2\]'),
        ([{**car, "bboxes": [{**box, "position": [True, 2, 3, 4]}]}], r"four finite numbers"),
        ([{**car, "bboxes": [{**box, "rotation": 10**400}]}], r'\["rotation"\] is 1000'),
        ([{**car, "bboxes": [0]}], r'\["bboxes"\]\[0\] is 0'),
    ]
    for doc, message in cases:
        path.write_text(json.dumps(doc))
        with pytest.raises(ScanError, match=message) as err:
            read_radiate_boxes(path, 1)
        assert str(path) in str(err.value)
    path.write_text(
        '[{"id": 1, "class_name": "car", "bboxes": [{"position": [NaN, 2, 3, 4], "rotation": 0}]}]'
    )
    with pytest.raises(ScanError, match=r"is \[nan, 2, 3, 4\], expected four finite"):
        read_radiate_boxes(path, 1)
