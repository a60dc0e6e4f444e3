"""The ROS nodes' parameters, declared once and checked before a node starts: no ROS here.

Each node lists its parameters as :class:`Param` (name, default, type, one line of
help, a check); :func:`parse` turns the values ROS hands over into checked Python
values or raises :class:`ParameterError` naming the first bad one, which the node
logs as its one error line before it exits. ``None`` is "not set".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any


class ParameterError(ValueError):
    """A parameter a node cannot start with; the message names it and says why."""


Check = Callable[[Any], "str | None"]


@dataclass(frozen=True)
class Param:
    """One ROS parameter.

    Attributes:
        name: the parameter's name (``-p name:=value``).
        default: its value when not given; ``None`` for "not set".
        kind: ``float``, ``int``, ``bool`` or ``str``; an integer is taken for a float.
        help: one line for ``ros2 param describe`` and the README.
        check: returns what is wrong with a value, or None when it is fine.
    """

    name: str
    default: Any
    kind: type
    help: str
    check: Check | None = None


def positive(value: float) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value: float) -> str | None:
    return None if value >= 0 else "must be >= 0"


def probability(value: float) -> str | None:
    return None if 0.0 <= value <= 1.0 else "must be in [0, 1]"


def one_of(*choices: str) -> Check:
    def check(value: str) -> str | None:
        return None if value in choices else f"must be one of {', '.join(choices)}"

    return check


def _coerce(param: Param, value: Any) -> Any:
    if value is None:
        return None
    kind = param.kind
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise ParameterError(
            f"parameter {param.name} must be a {kind.__name__}, got {value!r} "
            f"({type(value).__name__})"
        )
    if isinstance(value, float) and not math.isfinite(value):
        raise ParameterError(f"parameter {param.name} must be finite, got {value}")
    return value


def parse(params: Iterable[Param], values: Mapping[str, Any]) -> dict[str, Any]:
    """Checked values by name: the given ones, else the defaults.

    Raises:
        ParameterError: a value of the wrong type, not finite, or failing its check.
    """
    out: dict[str, Any] = {}
    for param in params:
        value = _coerce(param, values.get(param.name, param.default))
        if value is not None and param.check is not None:
            problem = param.check(value)
            if problem:
                raise ParameterError(f"parameter {param.name} {problem}, got {value!r}")
        out[param.name] = value
    return out


def all_or_none(values: Mapping[str, Any], *names: str) -> tuple[Any, ...] | None:
    """The named values together, None when none is set; ParameterError for some only."""
    given = [values[name] for name in names]
    if all(v is None for v in given):
        return None
    if any(v is None for v in given):
        missing = [name for name, v in zip(names, given, strict=True) if v is None]
        raise ParameterError(
            f"parameters {', '.join(names)} go together: {', '.join(missing)} not set"
        )
    return tuple(given)


#: ``selfnav-ros``, the navigator node.
NAVIGATOR_PARAMS: tuple[Param, ...] = (
    Param(
        "controller",
        "greedy",
        str,
        "a controller name (vfh, greedy, ...), a model directory, or an exported .onnx file",
    ),
    Param("rate_hz", 20.0, float, "cmd_vel publication rate, Hz", positive),
    Param("max_age_s", 0.5, float, "inputs older than this stop the robot, s", positive),
    Param("goal_bearing_deg", 0.0, float, "bearing to drive on, deg clockwise from north"),
    Param("goal_x", None, float, "goal point x (with goal_y; needs the position topic), m"),
    Param("goal_y", None, float, "goal point y, m"),
    Param("goal_tolerance_m", 0.5, float, "stop within this distance of the goal point", positive),
    Param(
        "heading_source",
        "imu",
        str,
        "imu (sensor_msgs/Imu on imu) or compass (std_msgs/Float64 on compass)",
        one_of("imu", "compass"),
    ),
)

#: ``selfnav-ros-sim``, the simulated robot.
SIM_PARAMS: tuple[Param, ...] = (
    Param("world", "", str, "world JSON file (selfnav world); empty: the generated arena"),
    Param("world_seed", 0, int, "seed of the generated arena when no world file", non_negative),
    Param("seed", 0, int, "seed of sensor noise and of a random start", non_negative),
    Param("start_x", None, float, "start pose x, m (with start_y, start_yaw)"),
    Param("start_y", None, float, "start pose y, m"),
    Param("start_yaw", None, float, "start yaw, rad counter-clockwise from east"),
    Param("random_start", False, bool, "start at a random point of a random start zone"),
    Param("goal_bearing_deg", 0.0, float, "the goal end's bearing, deg clockwise from north"),
    Param(
        "scan_layout",
        "model",
        str,
        "model (667 beams over 240 deg) or urg (the URG-04LX as urg_node publishes it)",
        one_of("model", "urg"),
    ),
    Param("scan_rate_hz", 10.0, float, "scan rate, Hz of simulated time", positive),
    Param("imu_rate_hz", 20.0, float, "imu rate, Hz of simulated time", positive),
    Param("odom_rate_hz", 20.0, float, "odom and bumper rate, Hz of simulated time", positive),
    Param("clock_rate_hz", 100.0, float, "/clock rate, Hz of simulated time", positive),
    Param("real_time_factor", 1.0, float, "simulated seconds per wall-clock second", positive),
    Param(
        "lockstep",
        False,
        bool,
        "step time by /clock_rate_hz only once the controller has answered each step and scan",
    ),
    Param(
        "lockstep_timeout_s",
        1.0,
        float,
        "lockstep: wall-clock seconds to wait for an answer before stepping on",
        positive,
    ),
    Param("cmd_timeout_s", 0.5, float, "a cmd_vel older than this stops the robot, s", positive),
    Param("lidar_noise", False, bool, "the URG-04LX range-noise model"),
    Param("lidar_dropout", 0.0, float, "chance that a beam reads NaN", probability),
    Param("compass_noise_deg", 0.0, float, "1-sigma heading noise, deg", non_negative),
)

#: ``selfnav-ros-record``, the bag recorder.
RECORDER_PARAMS: tuple[Param, ...] = (
    Param("out", "", str, "bag directory to create (must not exist)"),
    Param("storage", "mcap", str, "rosbag2 storage: mcap or sqlite3", one_of("mcap", "sqlite3")),
)
