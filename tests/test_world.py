"""The world model: selfnav-world/1 JSON round trips and validation that names the field."""

from __future__ import annotations

import contextlib
import copy
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfnav import Box, StartZone, World, WorldError

VALID = {
    "format": "selfnav-world/1",
    "width": 20.0,
    "length": 100.0,
    "boxes": [{"x": 3.0, "y": 10.0, "w": 1.0, "h": 0.5, "yaw": 0.0}],
    "start_zones": [{"x": 10.0, "y": 2.0, "r": 1.0}],
}


def edited(path: tuple, value: object = None, delete: bool = False) -> dict:
    """A copy of ``VALID`` with one entry replaced (or deleted)."""
    data = copy.deepcopy(VALID)
    target = data
    for key in path[:-1]:
        target = target[key]
    if delete:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


# -- round trips -----------------------------------------------------------------------


def test_the_spec_example_loads():
    world = World.from_dict(VALID)
    assert world.width == 20.0 and world.length == 100.0
    assert world.boxes == (Box(3.0, 10.0, 1.0, 0.5, 0.0),)
    assert world.start_zones == (StartZone(10.0, 2.0, 1.0),)


def test_dict_round_trip_is_equal(default_world):
    again = World.from_dict(default_world.to_dict())
    assert again == default_world
    assert again.to_dict() == default_world.to_dict()


def test_save_and_load_round_trip_is_byte_identical(default_world, tmp_path):
    path = tmp_path / "w.json"
    default_world.save(path)
    text = path.read_text()
    assert text == default_world.to_json()
    loaded = World.load(path)
    assert loaded == default_world
    assert loaded.to_json() == text
    loaded.save(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == path.read_bytes()
    assert not list(tmp_path.glob("*.tmp"))  # the atomic write cleaned up after itself


def test_to_json_is_the_documented_format(default_world):
    data = json.loads(default_world.to_json())
    assert data["format"] == "selfnav-world/1"
    assert set(data) == {"format", "width", "length", "boxes", "start_zones"}
    assert set(data["boxes"][0]) == {"x", "y", "w", "h", "yaw"}
    assert set(data["start_zones"][0]) == {"x", "y", "r"}


def test_a_world_built_from_integers_has_the_same_json_as_one_built_from_floats(tmp_path):
    # The same world must give the same bytes however its numbers were typed.
    ints = World(20, 100, (Box(3, 10, 1, 1),), (StartZone(10, 2, 1),))
    floats = World(20.0, 100.0, (Box(3.0, 10.0, 1.0, 1.0, 0.0),), (StartZone(10.0, 2.0, 1.0),))
    assert ints == floats
    assert ints.to_json() == floats.to_json()
    assert ints.world_id == floats.world_id
    ints.save(tmp_path / "w.json")
    assert World.load(tmp_path / "w.json").to_json() == ints.to_json()


def test_box_yaw_is_optional_in_json():
    data = edited(("boxes", 0, "yaw"), delete=True)
    assert World.from_dict(data).boxes[0].yaw == 0.0


def test_world_id_identifies_content(default_world):
    assert default_world.world_id == World.from_json(default_world.to_json()).world_id
    assert default_world.world_id != World.from_dict(VALID).world_id
    assert len(default_world.world_id) == 16


# -- validation ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (edited(("format",), "selfnav-world/9"), "format"),
        (edited(("format",), delete=True), "format"),
        (edited(("width",), delete=True), "width"),
        (edited(("length",), delete=True), "length"),
        (edited(("boxes",), delete=True), "boxes"),
        (edited(("start_zones",), delete=True), "start_zones"),
        (edited(("width",), -20.0), "width"),
        (edited(("length",), 0.0), "length"),
        (edited(("width",), math.nan), "width"),
        (edited(("width",), "20"), "width"),
        (edited(("boxes",), {"x": 1}), "boxes"),
        (edited(("boxes", 0), [3, 10, 1, 1]), "boxes[0]"),
        (edited(("boxes", 0, "h"), delete=True), "boxes[0].h"),
        (edited(("boxes", 0, "w"), -1.0), "boxes[0].w"),
        (edited(("boxes", 0, "h"), 0.0), "boxes[0].h"),
        (edited(("boxes", 0, "x"), math.nan), "boxes[0].x"),
        (edited(("boxes", 0, "y"), math.inf), "boxes[0].y"),
        (edited(("boxes", 0, "yaw"), math.nan), "boxes[0].yaw"),
        (edited(("boxes", 0, "x"), "3"), "boxes[0].x"),
        (edited(("boxes", 0, "w"), True), "boxes[0].w"),
        (edited(("boxes", 0, "colour"), "red"), "boxes[0]"),
        (edited(("boxes", 0, "x"), 19.9), "boxes[0]"),
        (edited(("boxes", 0, "y"), -3.0), "boxes[0]"),
        (edited(("boxes", 0), {"x": 0.6, "y": 10, "w": 1, "h": 1, "yaw": math.pi / 4}), "boxes[0]"),
        (edited(("start_zones",), []), "start_zones"),
        (edited(("start_zones", 0), {"x": 3.0, "y": 10.0, "r": 0.2}), "start_zones[0]"),
        (edited(("start_zones", 0), {"x": 3.0, "y": 11.0, "r": 1.0}), "start_zones[0]"),
        (edited(("start_zones", 0), {"x": 0.5, "y": 2.0, "r": 1.0}), "start_zones[0]"),
        (edited(("start_zones", 0, "r"), -1.0), "start_zones[0].r"),
        (edited(("start_zones", 0, "y"), math.nan), "start_zones[0].y"),
        (edited(("start_zones", 0, "r"), delete=True), "start_zones[0].r"),
        (edited(("robots",), []), "robots"),
    ],
)
def test_invalid_worlds_raise_an_error_naming_the_field(data, field):
    with pytest.raises(WorldError) as caught:
        World.from_dict(data)
    assert field in str(caught.value)


def test_start_zone_overlapping_a_box_names_both():
    data = edited(("start_zones", 0), {"x": 3.0, "y": 11.0, "r": 1.0})
    with pytest.raises(WorldError, match=r"start_zones\[0\].*boxes\[0\]"):
        World.from_dict(data)


def test_second_box_at_fault_is_named_by_its_index():
    data = copy.deepcopy(VALID)
    data["boxes"].append({"x": 5.0, "y": 20.0, "w": -0.5, "h": 1.0})
    with pytest.raises(WorldError, match=r"boxes\[1\]\.w"):
        World.from_dict(data)


def test_world_error_is_a_value_error():
    assert issubclass(WorldError, ValueError)


@pytest.mark.parametrize("text", ["[]", "null", "42", '"world"'])
def test_non_object_json_is_rejected(text):
    with pytest.raises(WorldError, match="object"):
        World.from_json(text)


@pytest.mark.parametrize("data", [None, [], "selfnav-world/1", 3.0])
def test_from_dict_rejects_non_objects(data):
    with pytest.raises(WorldError, match="object"):
        World.from_dict(data)


def test_malformed_json_says_where():
    with pytest.raises(WorldError, match=r"not valid JSON.*line 1") as caught:
        World.from_json('{"format": "selfnav-world/1", "width": ', source="w.json")
    assert "w.json" in str(caught.value)


def test_nan_in_json_text_names_the_field():
    text = json.dumps(VALID).replace('"x": 3.0', '"x": NaN')
    with pytest.raises(WorldError, match=r"boxes\[0\]\.x"):
        World.from_json(text)


def test_load_names_the_file_and_the_field(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(edited(("boxes", 0, "w"), -1.0)))
    with pytest.raises(WorldError) as caught:
        World.load(path)
    assert str(path) in str(caught.value)
    assert "boxes[0].w" in str(caught.value)


def test_load_of_a_missing_file_is_a_world_error(tmp_path):
    with pytest.raises(WorldError, match="cannot read"):
        World.load(tmp_path / "nope.json")


@pytest.mark.parametrize(
    ("boxes", "zones", "field"),
    [
        ((Box(math.nan, 10, 1, 1),), (StartZone(10, 2, 1),), "boxes[0].x"),
        ((Box(3, 10, -1, 1),), (StartZone(10, 2, 1),), "boxes[0].w"),
        ((Box(25, 10, 1, 1),), (StartZone(10, 2, 1),), "boxes[0]"),
        ((Box(10, 2, 1, 1),), (StartZone(10, 2, 1),), "start_zones[0]"),
        ((), (StartZone(10, math.inf, 1),), "start_zones[0].y"),
        ((), (), "start_zones"),
    ],
)
def test_constructing_an_invalid_world_directly_fails_the_same_way(boxes, zones, field):
    with pytest.raises(WorldError) as caught:
        World(20.0, 100.0, boxes, zones)
    assert field in str(caught.value)


# -- the parser never fails any other way ----------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)
FIELD_PATHS = [
    ("format",),
    ("width",),
    ("length",),
    ("boxes",),
    ("boxes", 0),
    ("boxes", 0, "x"),
    ("boxes", 0, "w"),
    ("boxes", 0, "yaw"),
    ("start_zones",),
    ("start_zones", 0),
    ("start_zones", 0, "r"),
]


@settings(max_examples=100, deadline=None)
@given(path=st.sampled_from(FIELD_PATHS), value=json_values)
def test_any_json_value_in_any_field_loads_or_raises_world_error(path, value):
    data = edited(path, value)
    try:
        world = World.from_dict(data)
    except WorldError as exc:
        assert str(exc)
    else:
        assert World.from_json(world.to_json()) == world


@settings(max_examples=50, deadline=None)
@given(value=json_values)
def test_any_json_document_loads_or_raises_world_error(value):
    with contextlib.suppress(WorldError):  # anything else (TypeError, ...) fails the test
        World.from_json(json.dumps(value))


def test_an_integer_too_large_for_a_float_is_a_world_error():
    with pytest.raises(WorldError, match=r"boxes\[0\]\.x"):
        World.from_json(json.dumps(VALID).replace('"x": 3.0', '"x": 1' + "0" * 400))
