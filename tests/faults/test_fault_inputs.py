"""Cases 8-12, 14 and 15 of issue 14: worlds checked for use, bad sensor data refused by
every controller, former tracebacks now one line, crafted models and names refused,
Gymnasium options checked, and a reproduction that repairs its cache."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from selfnav import Box, Pose, StartZone, World, load_controller
from selfnav.data.images import scan_to_image
from selfnav.model import ModelError, ModelSpec
from selfnav.sim.shapes import WorldError
from selfnav.sim.usability import check_usable, goal_reachable, zone_problems

NARROW = World(0.5, 20.0, start_zones=(StartZone(0.25, 1.0, 0.2),))
#: A start zone too small, hard against the west wall (the bumper is 0.30 m).
AGAINST_WALL = World(20.0, 20.0, start_zones=(StartZone(5.0, 5.0, 1.0), StartZone(0.15, 10.0, 0.1)))
#: A goal end walled off by a box across the whole arena.
WALLED = World(
    10.0, 20.0, boxes=(Box(5.0, 10.0, 10.0, 0.5),), start_zones=(StartZone(5.0, 2.0, 1.0),)
)


@pytest.fixture
def world_files(tmp_path):
    files = {}
    for name, world in (("narrow", NARROW), ("wall", AGAINST_WALL), ("walled", WALLED)):
        files[name] = tmp_path / f"{name}.json"
        world.save(files[name])
    return files


def test_world_check_reports_the_bumper_and_the_goal_end(world_files, tmp_path, cli, refused):
    rc, out, _ = cli("world", "--out", tmp_path / "ok.json")
    rc, out, _ = cli("world", "--check", tmp_path / "ok.json")
    assert rc == 0 and "bumper fits in all" in out and "goal end (north) is reachable" in out
    line = refused("world", "--check", world_files["narrow"])
    assert "start_zones[0]" in line and "no room for the robot's bumper" in line
    assert "0.5 m wide" in line
    assert "start_zones[1]" in refused("world", "--check", world_files["wall"])
    assert "goal end" in refused("world", "--check", world_files["walled"])
    assert not goal_reachable(WALLED) and zone_problems(WALLED) == []


@pytest.mark.parametrize(
    "argv",
    [
        ["collect", "--good", "10", "--out", "{tmp}/d", "--quiet", "--world", "{world}"],
        [
            "evaluate",
            "greedy",
            "--decisions",
            "5",
            "--seeds",
            "1",
            "--out",
            "{tmp}/e",
            "--world",
            "{world}",
        ],
        ["scan", "--world", "{world}", "--at", "5,5", "--bearing", "0", "--png", "{tmp}/s.png"],
    ],
)
def test_commands_that_need_a_start_zone_say_which_fails(world_files, tmp_path, refused, argv):
    args = [a.format(tmp=tmp_path, world=world_files["wall"]) for a in argv]
    line = refused(*args)
    assert "start_zones[1] at (0.15, 10), r 0.1 m: no room for the robot's bumper" in line
    assert not any((tmp_path / n).exists() for n in ("d", "e", "s.png"))


def test_the_api_and_gymnasium_say_which_zone_fails():
    with pytest.raises(WorldError, match=r"start_zones\[0\]"):
        check_usable(NARROW)
    from selfnav import Simulator

    with pytest.raises(WorldError, match=r"start_zones\[1\]"):
        Simulator(AGAINST_WALL)
    gym = pytest.importorskip("gymnasium")
    import selfnav.envs  # noqa: F401

    with pytest.raises(WorldError, match=r"start_zones\[0\]"):
        gym.make("selfnav/Arena-v0", world=NARROW)


@pytest.mark.parametrize(
    "content, expect",
    [
        (b"[" * 100_000, "nested too deeply"),
        ('{"format": "selfnav-world/1"}'.encode("utf-16"), "not UTF-8 text"),
        (NARROW.to_json().replace('"width": 0.5', '"width": 1e999').encode(), "must be finite"),
    ],
)
def test_bad_world_files_are_one_line_naming_the_file(tmp_path, refused, content, expect):
    path = tmp_path / "w.json"
    path.write_bytes(content)
    for argv in (
        ["world", "--check", path],
        ["collect", "--good", "5", "--world", path, "--out", tmp_path / "d", "--quiet"],
        ["evaluate", "greedy", "--world", path, "--out", tmp_path / "e"],
        ["scan", "--world", path, "--at", "1,1", "--bearing", "0", "--png", tmp_path / "s.png"],
        ["demo", "--world", path, "--out", tmp_path / "demo"],
    ):
        line = refused(*argv)
        assert str(path) in line and expect in line, line


def test_former_tracebacks_are_one_line(tmp_path, refused):
    assert "horizon must be in 0..1000" in refused(
        "collect", "--good", "10", "--horizon", "100000", "--out", tmp_path / "d", "--quiet"
    )
    assert "learning_rate must be in" in refused(
        "train",
        tmp_path / "data",
        "--image",
        "2x67",
        "--learning-rate",
        "1e308",
        "--out",
        tmp_path / "m",
    )
    assert not (tmp_path / "d").exists() and not (tmp_path / "m").exists()


def test_a_truncated_run_is_one_line(tmp_path, cli, refused):
    rc, _, _ = cli("demo", "--out", tmp_path / "demo", "--decisions", "20")
    assert rc == 0
    run = tmp_path / "demo" / "run.npz"
    run.write_bytes(run.read_bytes()[:300])
    with run.open("rb") as handle, pytest.raises(zipfile.BadZipFile):  # numpy's own error
        np.load(handle)
    assert "cannot read run" in refused("animate", run, "--out", tmp_path / "a.gif")
    assert "cannot read run" in refused("bag", "export", run, "--out", tmp_path / "bag")
    assert not (tmp_path / "a.gif").exists() and not (tmp_path / "bag").exists()


def _write_model(tmp_path: Path, **image) -> Path:
    from selfnav.model.store import save_model

    spec = ModelSpec()
    tensors = {k: np.full(s, 0.01, np.float32) for k, s in spec.tensor_shapes().items()}
    path = save_model(tmp_path / "model", spec, tensors)
    meta = json.loads((path / "model.json").read_text())
    meta["image"].update(image)
    (path / "model.json").write_text(json.dumps(meta))
    return path


@pytest.mark.parametrize(
    "field, expect",
    [
        ({"max_range_m": float("inf")}, "image.max_range_m' must be a finite number"),
        ({"rows": 2.7}, "image.rows' must be a whole number"),
        ({"width": "67"}, "image.width' must be a whole number"),
        ({"fov_deg": -1}, "image.fov_deg' must be a finite number > 0"),
    ],
)
def test_crafted_model_fields_are_refused(tmp_path, refused, field, expect):
    model = _write_model(tmp_path, **field)
    assert expect in refused("evaluate", model, "--decisions", "5", "--out", tmp_path / "e")


def test_a_model_whose_weights_field_is_not_an_object_is_refused(tmp_path):
    model = _write_model(tmp_path)
    meta = json.loads((model / "model.json").read_text())
    meta["weights"] = "x"
    (model / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelError, match="'weights' must be an object"):
        load_controller(model)


def test_a_full_disk_while_saving_weights_is_an_os_error_naming_the_file(tmp_path, monkeypatch):
    import safetensors.numpy

    from selfnav.model.store import save_model

    def full(*a, **k):
        raise safetensors.SafetensorError("I/O error: No space left on device (os error 28)")

    monkeypatch.setattr(safetensors.numpy, "save_file", full)
    spec = ModelSpec()
    tensors = {k: np.zeros(s, np.float32) for k, s in spec.tensor_shapes().items()}
    with pytest.raises(OSError, match=r"weights\.safetensors.*No space left"):
        save_model(tmp_path / "m", spec, tensors)


@pytest.mark.parametrize("bad", ["nan", "negative"])
def test_onnx_models_with_impossible_outputs_are_refused_at_load(tmp_path, bad):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from onnx import TensorProto, helper

    from selfnav.model.onnx import FORMAT_KEY, SPEC_KEY, OnnxNet

    value = float("nan") if bad == "nan" else -1.0
    graph = helper.make_graph(
        [
            helper.make_node("Cast", ["image"], ["f"], to=TensorProto.FLOAT),
            helper.make_node("Flatten", ["f"], ["flat"]),
            helper.make_node("Slice", ["flat", "zero", "three", "one"], ["three_cols"]),
            helper.make_node("Mul", ["three_cols", "zerof"], ["zeros"]),
            helper.make_node("Add", ["zeros", "value"], ["probabilities"]),
        ],
        "crafted",
        [helper.make_tensor_value_info("image", TensorProto.UINT8, ["n", 2, 67])],
        [helper.make_tensor_value_info("probabilities", TensorProto.FLOAT, ["n", 3])],
        [
            helper.make_tensor("zero", TensorProto.INT64, [1], [0]),
            helper.make_tensor("three", TensorProto.INT64, [1], [3]),
            helper.make_tensor("one", TensorProto.INT64, [1], [1]),
            helper.make_tensor("zerof", TensorProto.FLOAT, [], [0.0]),
            helper.make_tensor("value", TensorProto.FLOAT, [], [value]),
        ],
    )
    proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    proto.ir_version = 8
    helper.set_model_props(
        proto, {SPEC_KEY: json.dumps(ModelSpec().to_dict()), FORMAT_KEY: "selfnav-model/1"}
    )
    path = tmp_path / "crafted.onnx"
    path.write_bytes(proto.SerializeToString())
    with pytest.raises(ModelError, match="not decision probabilities"):
        OnnxNet(path)


def test_a_model_folder_named_like_a_built_in_is_not_shadowed(tmp_path, monkeypatch, refused):
    _write_model(tmp_path).rename(tmp_path / "random")
    monkeypatch.chdir(tmp_path)
    line = refused("evaluate", "random", "--decisions", "5", "--seeds", "1", "--out", "e")
    assert "both a built-in controller and a model here; write ./random" in line
    assert load_controller("./random").spec.rows == 2


SCAN = np.full(667, 3.0)


@pytest.mark.parametrize("name", ["greedy", "vfh", "potential-field", "random"])
@pytest.mark.parametrize(
    "ranges, bearing, goal, expect",
    [
        (np.full(667, np.nan), 0.0, 0.0, "lidar looks faulty"),
        (np.where(np.arange(667) < 400, np.nan, 3.0), 0.0, 0.0, "lidar looks faulty"),
        (SCAN, float("nan"), 0.0, "bearing_deg"),
        (SCAN, 0.0, float("inf"), "goal_bearing_deg"),
        (-SCAN, 0.0, 0.0, "negative ranges"),
        (None, 0.0, 0.0, "got None"),
    ],
)
def test_every_controller_refuses_bad_sensor_data(name, ranges, bearing, goal, expect):
    controller = load_controller(name)
    with pytest.raises(ValueError, match=expect):
        controller.decide(ranges, bearing, goal_bearing_deg=goal)


@pytest.mark.parametrize(
    "ranges, bearing, goal, expect",
    [
        (SCAN, float("nan"), 0.0, "bearing_deg must be finite"),
        (SCAN, 0.0, float("nan"), "goal_bearing_deg must be finite"),
        (-SCAN, 0.0, 0.0, "negative ranges"),
        (None, 0.0, 0.0, "got None"),
    ],
)
def test_scan_to_image_refuses_bad_inputs(ranges, bearing, goal, expect):
    with pytest.raises(ValueError, match=expect):
        scan_to_image(ranges, bearing, goal)


@pytest.fixture(scope="module")
def env():
    """One Gymnasium env for the tests below (they only reset and step it)."""
    gym = pytest.importorskip("gymnasium")
    import selfnav.envs  # noqa: F401

    return gym.make("selfnav/Arena-v0").unwrapped


class TestGymnasium:
    @pytest.mark.parametrize(
        "options, expect",
        [
            ([1, 2], "must be a dict"),
            ("pose", "must be a dict"),
            ({"poze": (1, 1, 0)}, "unknown reset option"),
            ({"pose": (1, 2)}, "three finite"),
        ],
    )
    def test_bad_reset_options_are_refused(self, env, options, expect):
        with pytest.raises(ValueError, match=expect):
            env.reset(options=options)

    def test_a_pose_object_is_accepted(self, env):
        _, info = env.reset(options={"pose": Pose(2.0, 3.0, 0.5)})
        assert (info["x"], info["y"], info["yaw"]) == (2.0, 3.0, 0.5)

    @pytest.mark.parametrize("name", ["collision_penalty", "goal_bonus"])
    def test_non_finite_rewards_are_refused(self, name):
        pytest.importorskip("gymnasium")
        from selfnav.envs.arena import ArenaEnv

        with pytest.raises(ValueError, match=name):
            ArenaEnv(**{name: float("nan")})

    def test_a_faulty_scan_stops_the_episode(self, env, monkeypatch):
        env.reset(seed=0)
        monkeypatch.setattr(env.sim, "scan", lambda: np.full(667, np.nan))
        _, _, _, truncated, info = env.step(0)
        assert truncated and "lidar looks faulty" in info["sensor_fault"]


def test_reproduce_recomputes_a_step_whose_files_fail_verification(tmp_path):
    from selfnav.reproduce.runner import Runner, Step

    calls = []

    def task(config, inputs, out, context):
        calls.append(config["n"])
        (out / "run.json").write_text(json.dumps({"n": config["n"], "value": config["n"] * 2}))
        return {"n": config["n"]}

    steps = [Step("evaluate", f"seed {n}", {"n": n}) for n in range(3)]
    runner = Runner(tmp_path / "cache", {"evaluate": task})
    runner.run(steps)
    damaged = runner.cache.path(steps[1]) / "run.json"
    damaged.write_text("{}")  # the cached run replaced by {}
    stats = runner.run(steps)
    assert calls == [0, 1, 2, 1]
    assert [s.name for s in stats.repaired] == ["seed 1"] and len(stats.reused) == 2
    assert json.loads(damaged.read_text()) == {"n": 1, "value": 2}
    log = (tmp_path / "steps.log").read_text().splitlines()
    assert any(
        " repaired evaluate " in line and "changed since the step finished" in line for line in log
    )
    (runner.cache.path(steps[2]) / "step.json").write_text("[")
    assert [s.name for s in runner.run(steps).repaired] == ["seed 2"]
