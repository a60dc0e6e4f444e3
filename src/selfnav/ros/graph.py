"""What every selfnav ROS node shares: rclpy import, QoS, stamps, parameters, shutdown.

rclpy comes from wherever it is installed: the ``ros`` extra's wheels (``pip install
"selfnav[ros]"``) or a sourced ROS 2 install. Only the ``selfnav-ros*`` entry points
import this module.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterable
from types import FrameType
from typing import Any

from selfnav.ros.params import Param, ParameterError, parse

INSTALL_HINT = (
    "needs ROS 2's rclpy: pip install 'selfnav[ros]' (ROS 2 Kilted wheels), "
    "or source your ROS 2 install (e.g. /opt/ros/kilted/setup.bash) in this shell first"
)


def have_rclpy() -> bool:
    """Whether rclpy and the message packages the nodes use can be imported."""
    try:
        import geometry_msgs.msg  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
        import rosgraph_msgs.msg  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


def sensor_qos() -> Any:
    """The sensor-data profile (best effort, keep last 5): it matches reliable and
    best-effort publishers alike, where a reliable subscription refuses best effort."""
    from rclpy.qos import qos_profile_sensor_data

    return qos_profile_sensor_data


def stamp_s(msg: Any, fallback: float) -> float:
    """A message's header stamp in seconds; ``fallback`` for an unstamped (zero) one."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None or (stamp.sec == 0 and stamp.nanosec == 0):
        return fallback
    return stamp.sec + stamp.nanosec * 1e-9


def time_msg(t_s: float) -> Any:
    """A ``builtin_interfaces/Time`` for ``t_s`` seconds."""
    from builtin_interfaces.msg import Time

    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def declare(node: Any, params: Iterable[Param]) -> dict[str, Any]:
    """Declare ``params`` on an rclpy node and return their checked values.

    Types are checked here rather than by rclpy, so ``rate_hz:=5`` is taken as 5.0
    and a wrong type is one clear :class:`ParameterError`.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    params = tuple(params)
    values = {
        p.name: node.declare_parameter(
            p.name, p.default, ParameterDescriptor(description=p.help, dynamic_typing=True)
        ).value
        for p in params
    }
    return parse(params, values)


def run_node(name: str, make: Callable[[], Any], argv: list[str] | None) -> int:
    """Run the rclpy node ``make()`` builds until SIGINT or SIGTERM; 0 after a clean
    stop, 2 for bad parameters. The node's ``on_shutdown()`` leaves the robot safe.

    rclpy's own signal handler would shut the context down before the node could
    publish its last message; here a signal only ends the spin, then the node's
    ``on_shutdown`` runs while the context is still valid.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    args = sys.argv if argv is None else [name, *argv]
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopping: list[int] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stopping.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: Any = None
    try:
        try:
            node = make()
        except (ParameterError, ValueError) as exc:
            rclpy.logging.get_logger(name).error(f"cannot start: {exc}")
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)  # type: ignore[arg-type]  # make() builds an rclpy Node
        while not stopping and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
        node.on_shutdown()
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
