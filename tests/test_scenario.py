import math

import numpy as np
import pytest

from cosearch import Scenario, ScenarioError, SearchModel, load_scenario, scenario_names


def test_scenario_names_are_exactly_the_shipped_scenarios():
    # heuristics.yaml and the training configs live beside the scenarios, not among them
    shipped = [
        "far_room",
        "office",
        "office_hetero",
        "office_mixed",
        "office_procgen",
        "tiny",
        "tiny_dp",
        "tiny_dp_shared",
        "two_wings",
    ]
    assert scenario_names() == [*shipped, "warehouse"]
    for name in scenario_names():
        load_scenario(name)  # each one loads by its name
    shipped_names = r"not a shipped name \['far_room', 'office'.*'warehouse'\]"
    with pytest.raises(ScenarioError, match=shipped_names):
        load_scenario("heuristics")


def test_shipped_scenarios_load_and_build():
    office = load_scenario("office")
    assert office.agents.count == 4
    assert len(office.camera.zooms) == 3 and len(office.camera.pans) >= 8
    assert len(office.camera.tilts) == 3 and len(office.recognizers) == 2
    assert office.camera.tilts[0] == pytest.approx(math.radians(-40))  # degrees in the file
    m = SearchModel(load_scenario("tiny"))
    assert m.n < 100 and m.m == 2


def test_overrides_merge_and_validate():
    s = load_scenario("tiny", budget=5.0, agents={"count": 1, "starts": "random"})
    assert s.budget == 5.0 and s.agents.count == 1
    with pytest.raises(ScenarioError, match="unknown key bugdet"):
        load_scenario("tiny", bugdet=5.0)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def set_path(d, path, value):
    *head, last = path
    for k in head:
        d = d[k]
    d[last] = value


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("region", "cell_size"), 0.0, r"region\.cell_size must be > 0.0, got 0\.0"),
        (("region", "cell_size"), -0.5, r"region\.cell_size"),
        (("region", "cell_size"), "big", r"region\.cell_size must be a number, got 'big'"),
        (("region", "colour"), "red", r"unknown key region\.colour"),
        (("region", "size"), [4.0, 3.0], r"region\.size must be a list of 3 numbers"),
        (("camera", "zooms_deg"), [[0, 40]], r"camera\.zooms_deg\[0\]\[0\] must be > 0.0, got 0"),
        (("camera", "zooms_deg"), [[60, 180]], r"camera\.zooms_deg\[0\]\[1\] must be < 180"),
        (("camera", "reference_zoom_deg"), [200, 40], r"camera\.reference_zoom_deg\[0\]"),
        (("camera", "tilts_deg"), [], r"camera\.tilts_deg must not be empty"),
        (("agents", "priors"), {"reliability": 1.5, "p_out": 0.1}, r"reliability must be <= 1"),
        (("agents", "priors"), {"reliability": -0.1, "p_out": 0.1}, r"reliability must be >= 0"),
        (("agents", "count"), 0, r"agents\.count must be >= 1, got 0"),
        (("agents", "count"), 2.5, r"agents\.count must be an integer, got 2\.5"),
        (("target", "p_out"), 1.0, r"target\.p_out must be < 1"),
        (("budget",), -1, r"budget must be > 0"),
        (("recognizers",), [], r"recognizers must list at least one"),
        (("robot", "camera_height"), 5.0, r"robot\.camera_height 5\.0 must be below"),
    ],
)
def test_bad_values_name_key_and_value(box_dict, path, value, match):
    set_path(box_dict, path, value)
    with pytest.raises(ScenarioError, match=match):
        Scenario.from_dict(box_dict)


def test_missing_key_is_named(box_dict):
    del box_dict["robot"]["speed"]
    with pytest.raises(ScenarioError, match=r"missing key robot\.speed"):
        Scenario.from_dict(box_dict)


def test_viewpoint_inside_wall_raises(box_dict):
    box_dict["agents"]["starts"] = [[0.75, 1.25], [2.25, 1.25]]  # the second is in the wall
    with pytest.raises(ScenarioError, match=r"agents\.starts\[1\] \[2\.25, 1\.25\]"):
        SearchModel(Scenario.from_dict(box_dict))


def test_region_without_free_floor_raises(box_dict):
    box_dict["region"]["furniture"] = [{"kind": "floor", "min": [0, 0, 0], "max": [4, 3, 0.3]}]
    with pytest.raises(ScenarioError, match="no free floor"):
        SearchModel(Scenario.from_dict(box_dict))


def test_furniture_kind_needs_a_weight(box_dict):
    box_dict["region"]["furniture"] = [{"kind": "sofa", "min": [0, 0, 0], "max": [1, 1, 0.5]}]
    with pytest.raises(ScenarioError, match=r"region\.furniture\[0\]\.kind 'sofa'"):
        Scenario.from_dict(box_dict)


def test_yaml_error_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nregion:\n  size: [1, 2\n  cell_size: 0.5\n")
    with pytest.raises(ScenarioError, match=rf"YAML error in {bad}:\d+"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.yaml")


def test_missing_detection_table_is_named(box_dict, tmp_path):
    box_dict["recognizers"][0]["detection"] = {"kind": "table", "file": "nothere.npz"}
    with pytest.raises(ScenarioError, match="recognizers 'r'.*does not exist"):
        SearchModel(Scenario.from_dict(box_dict, base_dir=tmp_path))


def test_table_recognizer_from_file(box_dict, tmp_path):
    theta = np.linspace(-0.6, 0.6, 7)
    delta = np.linspace(-0.4, 0.4, 5)
    l = np.linspace(0.2, 3.0, 8)
    b0 = np.full((7, 5, 8), 0.5)
    np.savez(tmp_path / "b0.npz", theta=theta, delta=delta, l=l, b0=b0)
    box_dict["recognizers"][0]["detection"] = {"kind": "table", "file": "b0.npz"}
    m = SearchModel(Scenario.from_dict(box_dict, base_dir=tmp_path))
    idx, val = m.detection.detection(0, 0)
    assert idx.size > 0 and np.allclose(val[val > 0], 0.5)
