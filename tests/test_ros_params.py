"""The ROS nodes' parameters: checked before a node starts, one clear message for a bad one."""

import re
from pathlib import Path

import pytest

from selfnav.ros import node, record, sim_node
from selfnav.ros.params import (
    NAVIGATOR_PARAMS,
    RECORDER_PARAMS,
    SIM_PARAMS,
    ParameterError,
    all_or_none,
    parse,
)

README = Path(__file__).resolve().parents[1] / "README.md"


def test_defaults_and_integers_for_floats():
    values = parse(NAVIGATOR_PARAMS, {"rate_hz": 5})
    assert values["rate_hz"] == 5.0 and isinstance(values["rate_hz"], float)
    assert values["controller"] == "greedy" and values["goal_x"] is None


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"rate_hz": -1.0}, "parameter rate_hz must be > 0, got -1.0"),
        ({"max_age_s": 0}, "parameter max_age_s must be > 0"),
        ({"goal_x": float("nan")}, "parameter goal_x must be finite, got nan"),
        ({"rate_hz": "fast"}, "parameter rate_hz must be a float, got 'fast'"),
        ({"heading_source": "gps"}, "parameter heading_source must be one of imu, compass"),
        ({"goal_tolerance_m": True}, "parameter goal_tolerance_m must be a float"),
    ],
)
def test_a_bad_value_names_its_parameter(given, message):
    with pytest.raises(ParameterError, match=re.escape(message)):
        parse(NAVIGATOR_PARAMS, given)


def test_a_goal_point_needs_both_coordinates():
    with pytest.raises(ParameterError, match="goal_y not set"):
        node.navigator_config(parse(NAVIGATOR_PARAMS, {"goal_x": 3.0}))
    config = node.navigator_config(parse(NAVIGATOR_PARAMS, {"goal_x": 3.0, "goal_y": 4}))
    assert config.goal_point == (3.0, 4.0)
    assert all_or_none({"a": None, "b": None}, "a", "b") is None


def test_the_sim_starts_where_told_and_refuses_a_pose_inside_a_box(default_world):
    values = parse(SIM_PARAMS, {"start_x": 10.0, "start_y": 3.0, "start_yaw": 0.5})
    base, layout = sim_node.base_from_params(values)
    assert (base.state.pose.x, base.state.pose.y, base.state.pose.yaw) == (10.0, 3.0, 0.5)
    assert layout.beams == 667
    box = default_world.boxes[0]
    inside = {"start_x": box.x, "start_y": box.y, "start_yaw": 0.0}
    with pytest.raises(ParameterError, match="start pose"):
        sim_node.base_from_params(parse(SIM_PARAMS, inside))
    with pytest.raises(ParameterError, match="parameter world"):
        sim_node.base_from_params(parse(SIM_PARAMS, {"world": "/no/such/world.json"}))


def test_the_urg_layout_casts_its_own_beams():
    base, layout = sim_node.base_from_params(parse(SIM_PARAMS, {"scan_layout": "urg"}))
    assert layout.beams == 683 and base.scan(layout.centre).shape == (683,)
    assert base.sim.lidar.config.angle_increment == pytest.approx(layout.angle_increment)


@pytest.mark.parametrize("module", [node, sim_node, record])
def test_without_rclpy_the_entry_points_say_how_to_get_it(monkeypatch, capsys, module):
    monkeypatch.setattr(module, "have_rclpy", lambda: False)
    assert module.main([]) == 2
    assert "pip install 'selfnav[ros]'" in capsys.readouterr().err


def test_the_readme_documents_every_parameter():
    text = README.read_text()
    for param in (*NAVIGATOR_PARAMS, *SIM_PARAMS, *RECORDER_PARAMS):
        assert f"`{param.name}`" in text, param.name


def test_the_recorder_needs_a_new_bag_directory(tmp_path):
    pytest.importorskip("rosbags", reason="the bag extra: pip install selfnav[bag]")
    with pytest.raises(ParameterError, match="parameter out must name"):
        record.open_writer("", "mcap")
    with pytest.raises(ParameterError, match="exists already"):
        record.open_writer(str(tmp_path), "mcap")
    writer = record.open_writer(str(tmp_path / "new"), "mcap")
    writer.close()
    assert (tmp_path / "new" / "metadata.yaml").exists()
