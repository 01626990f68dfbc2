from __future__ import annotations

import tomllib

import numpy as np
import pytest

from rotsim.pipeline import truth
from rotsim.scene import SceneError, load_scene, parse_scene, table2, truth_toml


def test_table2_is_encoded_once_with_113_targets():
    cases = table2()
    assert len(cases) == 29
    assert sum(len(v) for v in cases.values()) == 113
    assert len(cases["j"]) == 5  # case j has no Human-5
    e = {t["name"]: (t["range_m"], t["angle_deg"]) for t in cases["e"]}
    assert e["Human-4"] == (15, 0) and e["Drone"] == (5, 120)
    oo = {t["name"]: (t["range_m"], t["angle_deg"]) for t in cases["oo"]}
    assert oo == {"Drone": (11, 180), "Car": (25, 30)}


def test_load_table2_case_builds_targets():
    scene = load_scene("table2:aa")
    assert [t.kind for t in scene.targets] == ["drone", "car"]
    assert scene.targets[1].range_m == 25 and scene.targets[1].angle_deg == 60
    with pytest.raises(SceneError, match="unknown Table 2 case 'zz'"):
        load_scene("table2:zz")


def _scene(text: str, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scene(str(p))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[target]]\nkind = "tank"\nrange_m = 5\nangle_deg = 0\n', "kind = 'tank'"),
        (
            '[[target]]\nkind = "person"\nrange_m = 5\nangle_deg = 0\ncolour = 1\n',
            "unknown key 'colour'",
        ),
        (
            '[[target]]\nkind = "person"\nrange_m = -5\nangle_deg = 0\n',
            "range_m = -5 is out of range",
        ),
        ('[[target]]\nkind = "person"\nangle_deg = 0\n', "missing key 'range_m'"),
        ('[[target]]\nkind = "drone"\nrange_m = 5\nangle_deg = 0\nswerling = 2\n', "swerling = 2"),
        (
            '[radar]\nslope = 1\n[[target]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n',
            "unknown radar field 'slope'",
        ),
        (
            '[radar]\nframes = 0\n[[target]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n',
            "frames must be an integer >= 1",
        ),
        ("[weather]\nrain = 1\n", "unknown table 'weather'"),
        ("[sweep]\nseeds = 2\n", "[sweep] is a sweep grid's table, not a scene's"),
        (
            '[[targets]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n',
            "unknown table 'targets' (the targets are [[target]] tables)",
        ),
        ('[[target]]\nkind = "map"\nrange_m = 5\nangle_deg = 0\n', "is a sweep grid's"),
        (
            '[radar]\nrotor = 1\n[[target]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n',
            "expected one of samples",
        ),
        (
            "[radar]\nrotor_deg_per_s = 45.0\nframe_period_s = 0.01\n"
            '[[target]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n',
            "give one of them",
        ),
        (
            "[clutter]\nenabled = false\nbright = 3\n"
            '[[target]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n',
            "enabled = false takes no other key; got bright",
        ),
        ("[radar]\nframes = 10\n", "at least one [[target]]"),
        ("this is = not toml [", "not valid TOML"),
    ],
)
def test_scene_errors_name_the_key(tmp_path, text, message):
    with pytest.raises(SceneError) as err:
        _scene(text, tmp_path)
    assert message in str(err.value)


def test_missing_scene_file():
    with pytest.raises(SceneError, match="does not exist"):
        load_scene("/nonexistent/scene.toml")


def test_overrides_and_truth_round_trip(tmp_path):
    scene = _scene(
        "[radar]\nframes = 400\nfov_deg = 90.0\n[beam]\nhpbw_az_deg = 25.0\n"
        "[clutter]\nsigma0_db = -30.0\n"
        '[[target]]\nkind = "car"\nrange_m = 15\nangle_deg = 45\nheading_deg = 30\n'
        '[[target]]\nkind = "drone"\nname = "uav"\nrange_m = 8\nangle_deg = 80\nheight_m = 2.5\n'
        "velocity_mps = [0.5, 0.0, 0.0]\n",
        tmp_path,
    )
    assert scene.radar.config.frames == 400
    assert float(scene.radar.beam.hpbw_az_deg) == 25.0
    assert float(scene.radar.clutter.sigma0_db) == -30.0
    assert scene.names == ("car-1", "uav")
    t = truth(scene)
    text = truth_toml(scene, t.measurable_range_m, t.measurable_angle_deg)
    back = tomllib.loads(text)
    assert back["radar"]["frames"] == 400
    assert back["target"][1]["height_m"] == 2.5
    # the truth file reads back as a scene with the same targets
    again = parse_scene(back, source="truth")
    assert [(x.kind, x.range_m, x.angle_deg) for x in again.targets] == [
        (x.kind, x.range_m, x.angle_deg) for x in scene.targets
    ]
    # the drone's measurable range is its slant range from the antenna (1 m high, 5 cm arm)
    assert t.measurable_range_m[1] == pytest.approx(np.hypot(8.0 - 0.05, 1.5), abs=0.02)
    # the gimbal (0.13 m forward, heading 0) pulls the power-weighted azimuth by about 0.1 deg
    gimbal_pull = np.degrees(0.13 * 0.1 * np.sin(np.radians(80.0)) / 8.0)
    assert t.measurable_angle_deg[1] == pytest.approx(80.0 - gimbal_pull, abs=0.02)


def test_measurable_angle_of_an_edge_target_stays_near_zero(tmp_path):
    # a car at 0 deg heading across the sweep has scatterers either side of the edge: its
    # power-weighted azimuth must come out near 0, not near 360, or its error reads as 360 deg
    scene = _scene(
        '[[target]]\nkind = "car"\nrange_m = 15\nangle_deg = 0\nheading_deg = 90\n', tmp_path
    )
    t = truth(scene)
    assert abs(t.measurable_angle_deg[0]) < 1.0
    # and one at the 180-degree edge near 180, not -180 (the sweep's middle is 90 deg)
    scene = _scene(
        '[[target]]\nkind = "car"\nrange_m = 15\nangle_deg = 180\nheading_deg = 90\n', tmp_path
    )
    assert abs(truth(scene).measurable_angle_deg[0] - 180.0) < 1.0


def test_the_rotor_speed_and_clutter_switch_of_a_scene(tmp_path):
    """[radar] rotor_deg_per_s sets the frame period as in a grid (the FoV in frames periods);
    [clutter] enabled = false switches the clutter off, enabled = true gives the default's."""
    point = '[[target]]\nkind = "point"\nrange_m = 5\nangle_deg = 0\n'
    scene = _scene(
        "[radar]\nframes = 400\nfov_deg = 180.0\nrotor_deg_per_s = 9.0\n"
        "[clutter]\nenabled = false\n" + point,
        tmp_path,
    )
    assert float(scene.radar.config.frame_period_s) == pytest.approx(180.0 / 400 / 9.0)
    assert int(scene.radar.clutter.bright) == 0
    assert float(scene.radar.clutter.sigma0_db) == -np.inf
    scene = _scene("[clutter]\nenabled = true\nsigma0_db = -30.0\n" + point, tmp_path)
    assert float(scene.radar.clutter.sigma0_db) == -30.0 and int(scene.radar.clutter.bright) == 24


def test_the_truth_of_a_scene_whose_source_has_a_newline_is_toml(tmp_path):
    # the source went into the first comment as it was: its second line was read as TOML
    scene = parse_scene(
        {"target": [{"kind": "point", "range_m": 5, "angle_deg": 0}]}, source="a\nb = [\x00"
    )
    text = truth_toml(scene, np.zeros(1), np.zeros(1))
    assert tomllib.loads(text)["target"][0]["range_m"] == 5.0
