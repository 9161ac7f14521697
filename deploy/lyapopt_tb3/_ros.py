"""rclpy plumbing shared by the controller node and the simulated robot: parameter declaration
from a ``params.Param`` table, velocity messages, and the shutdown sequence of docs/robot.md
("Shutdown pitfall"): rclpy's own signal handlers are off, SIGINT and SIGTERM set a flag that the
spin loop checks, and the caller publishes zero before the node is destroyed."""

from __future__ import annotations

import signal
from collections.abc import Iterable
from typing import Any

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from .params import Param, ParameterError

KINDS = {
    "string": Parameter.Type.STRING,
    "double": Parameter.Type.DOUBLE,
    "bool": Parameter.Type.BOOL,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
}
EXAMPLES = {
    "string": "a string",
    "double": "a double, e.g. 500.0",
    "bool": "true or false",
    "double_array": "a double array, e.g. [0.0, 0.0, 0.0]",
}
# reliable, depth 10: the robot's cmd_vel subscriber (docs/robot.md), odometry and /clock
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
CMD_QOS = RELIABLE


def usage(name: str, table: Iterable[Param]) -> str:
    """The --help text: every declared parameter with its type, default and allowed range."""
    lines = [f"usage: {name} [--ros-args -p NAME:=VALUE ...]", "", "parameters:"]
    for p in table:
        default = "(from spec or preset)" if p.default is None else repr(p.default)
        lines.append(f"  {p.name:<15} {p.kind:<12} {default:<22} {p.description}; {p.allowed}")
    return "\n".join(lines)


def console_main(name: str, table: Iterable[Param], run, argv: list[str] | None) -> int:
    """A console command: --help prints :func:`usage`, anything else goes to ``run(argv)``."""
    import sys

    argv = sys.argv if argv is None else argv
    if any(a in ("-h", "--help") for a in argv[1:2]):
        print(usage(name, table))
        return 0
    return run(argv)


def declare(node: Node, table: Iterable[Param]) -> dict[str, Any]:
    """Declare every parameter up front (read-only, with its description and range) and return
    the given values, None for those declared without a value and not set."""
    given: dict[str, Any] = {}
    for p in table:
        descriptor = ParameterDescriptor(
            name=p.name, description=p.description, additional_constraints=p.allowed, read_only=True
        )
        try:
            if p.default is None:
                node.declare_parameter(p.name, KINDS[p.kind], descriptor)
            else:
                node.declare_parameter(p.name, p.default, descriptor)
        except InvalidParameterTypeException as exc:
            got = str(exc).split(f"'{p.name}' to ", 1)[-1].split(", expecting")[0]
            raise ParameterError(
                f"parameter '{p.name}' must be {EXAMPLES[p.kind]} ({p.allowed}), got {got}"
            ) from None
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            value = None
        given[p.name] = list(value) if p.kind == "double_array" and value is not None else value
    return given


class VelocityMessage:
    """One reusable Twist or TwistStamped, filled per publish (no allocation in the loop)."""

    def __init__(self, stamped: bool, frame_id: str = "") -> None:
        self.stamped = stamped
        self.msg = TwistStamped() if stamped else Twist()
        if stamped:
            self.msg.header.frame_id = frame_id
        self.type = TwistStamped if stamped else Twist

    def fill(self, u1: float, u2: float, stamp_ns: int):
        twist = self.msg.twist if self.stamped else self.msg
        twist.linear.x = float(u1)
        twist.angular.z = float(u2)
        if self.stamped:
            self.msg.header.stamp.sec, self.msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        return self.msg


def twist_of(msg) -> tuple[float, float]:
    """(linear.x, angular.z) of a Twist or TwistStamped."""
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return twist.linear.x, twist.angular.z


class StopFlag:
    """Set by SIGINT or SIGTERM (Python handlers: they run between bytecodes, never inside a callback's
    publish), read by the spin loop."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum, frame) -> None:
        self.signal = signum

    def __bool__(self) -> bool:
        return self.signal is not None

    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal else "none"


def init(args: list[str] | None) -> tuple[Context, StopFlag]:
    """rclpy.init without rclpy's signal handlers (docs/robot.md), then ours."""
    context = Context()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    return context, StopFlag()


EXECUTORS = ("single", "events")


def make_executor(kind: str, context: Context):
    """single: rclpy's SingleThreadedExecutor; events: rclpy.experimental.EventsExecutor, which
    dispatches from C++ with less overhead but cannot pass message info to callbacks (Jazzy)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(node: Node, stop: StopFlag, kind: str = "single") -> None:
    """Spin until a signal arrives or the context shuts down; exceptions from callbacks propagate
    to the caller."""
    executor = make_executor(kind, node.context)
    executor.add_node(node)
    try:
        while not stop and node.context.ok():
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0)
