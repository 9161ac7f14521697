"""rclpy plumbing shared by the controller node and the simulated robot: parameter declaration
from a ``params.Param`` table, velocity messages, and the shutdown sequence of docs/robot.md
("Shutdown pitfall"): rclpy's own signal handlers are off, SIGINT and SIGTERM set a flag that the
spin loop checks, and the caller publishes zero before the node is destroyed."""

from __future__ import annotations

import re
import signal
import sys
import traceback
from collections.abc import Callable, Iterable
from typing import Any

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from .params import Param, ParameterError, unknown_parameters

KINDS = {
    "string": Parameter.Type.STRING,
    "double": Parameter.Type.DOUBLE,
    "bool": Parameter.Type.BOOL,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
}
EXAMPLES = {
    "string": "a string",
    "double": "a number, e.g. 500.0",
    "bool": "true or false",
    "double_array": "a list of numbers, e.g. [0.0, 0.0, 0.0]",
}


def must_be(p: Param) -> str:
    """What a parameter takes, for the one-line refusals."""
    if p.kind == "double_array":
        return f"a list of {p.allowed}, e.g. {ros_list(p.default or [0.0, 0.0, 0.0])}"
    return f"{EXAMPLES[p.kind]} ({p.allowed})"


def ros_list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"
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


ROS_OWN = ("use_sim_time", "start_type_description_service")  # what rclpy declares itself (bools)


def make_node(node: Node, name: str, context: Context) -> None:
    """``Node.__init__(node, name)``; rclpy's own parameters (ROS_OWN) given with the wrong type
    raise there (``-p use_sim_time:=1``): a ParameterError naming the parameter instead."""
    try:
        Node.__init__(node, name, context=context)
    except InvalidParameterTypeException as exc:
        m = re.match(r"Trying to set parameter '([^']*)' to '(.*)' of type '(\w+)', expecting type '(?:Type\.)?(\w+)'", str(exc))
        if m is None:
            raise
        wanted = "true or false" if m[4] == "BOOL" else f"of type {m[4].lower()}"
        raise ParameterError(f"parameter '{m[1]}' must be {wanted}, got {m[2]} ({m[3].lower()})") from None


def given_parameters(node: Node) -> dict[str, Parameter]:
    """The parameters the node was given (``-p``, ``--params-file``, for this node's name or all
    nodes): rclpy's own record of them, the dict its ``declare_parameter`` reads (rclpy has no public
    accessor; rclcpp's is ``get_parameter_overrides``)."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        raise RuntimeError("this rclpy keeps no _parameter_overrides: cannot check the given parameters")
    return dict(overrides)


def coerce(p: Param, value: Any) -> Any:
    """A given value as the parameter's kind: integers for doubles (``-p rate_hz:=500``) and in
    double arrays (``[1, 0.5, 0]`` from a params file); anything else of another type is refused in
    one line naming the parameter, what it takes and what it got."""

    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    ok = {
        "string": lambda v: isinstance(v, str),
        "bool": lambda v: isinstance(v, bool),
        "double": number,
        "double_array": lambda v: isinstance(v, (list, tuple)) and len(v) > 0 and all(number(x) for x in v),
    }[p.kind]
    if value is None or not ok(value):
        got = "nothing" if value is None else f"{list(value) if isinstance(value, (list, tuple)) else value!r}"
        raise ParameterError(f"parameter '{p.name}' must be {must_be(p)}, got {got}")
    if p.kind == "double":
        return float(value)
    if p.kind == "double_array":
        return [float(x) for x in value]
    return value


def declare(node: Node, table: Iterable[Param]) -> dict[str, Any]:
    """Declare every parameter up front (read-only, with its description and range) and return
    the given values, None for those declared without a value and not set. A given parameter that
    the table does not declare is refused (``params.unknown_parameters``: it names it and the
    closest declared one), as is one of the wrong type (:func:`coerce`)."""
    table = tuple(table)
    given = given_parameters(node)
    unknown = [name for name in given if name not in {p.name for p in table} and name not in ROS_OWN]
    if unknown:
        raise ParameterError(unknown_parameters(unknown, [p.name for p in table]))
    values: dict[str, Any] = {}
    for p in table:
        descriptor = ParameterDescriptor(
            name=p.name, description=p.description, additional_constraints=p.allowed, read_only=True
        )
        value = coerce(p, given[p.name].value) if p.name in given else p.default
        if value is None:
            node.declare_parameter(p.name, KINDS[p.kind], descriptor)
        else:
            node.declare_parameter(p.name, value, descriptor, ignore_override=True)
        values[p.name] = list(value) if p.kind == "double_array" and value is not None else value
    return values


_NUMBER = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN)")
_INTEGER = re.compile(r"[-+]?[0-9]+")


def normalise_arrays(args: list[str] | None, table: Iterable[Param]) -> list[str] | None:
    """``-p name:=[1, 0.5, 0]`` for a double_array parameter with the integers written as doubles
    (``[1.0, 0.5, 0.0]``): rcl refuses a list of mixed integers and doubles before the node exists,
    with a traceback. A list that is not all numbers is refused here, in one line naming the
    parameter, as is ``-p name:=`` (rcl's "error not set"). Other arguments pass as they are."""
    if args is None:
        return None
    arrays = {p.name: p for p in table if p.kind == "double_array"}
    out, in_ros, expect_rule = [], False, False
    for arg in args:
        if expect_rule:
            expect_rule = False
            name, sep, value = arg.partition(":=")
            if sep and not value:
                short = name.rpartition(":")[2]
                raise ParameterError(f"parameter '{short}' has no value (-p {arg}); an empty string is -p {arg}''")
            p = arrays.get(name.rpartition(":")[2]) if sep else None
            if p is not None and value.strip().startswith("["):
                arg = f"{name}:={_doubles(p, value)}"
        elif arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-p", "--param"):
            expect_rule = True
        out.append(arg)
    return out


def _doubles(p: Param, value: str) -> str:
    text = value.strip()
    items = [item.strip() for item in text[1:-1].split(",")] if text.endswith("]") else None
    if items == [""]:
        items = []
    if not items or not all(_NUMBER.fullmatch(item) for item in items):
        raise ParameterError(f"parameter '{p.name}' must be {must_be(p)}, got {text}")
    return "[" + ", ".join(item + ".0" if _INTEGER.fullmatch(item) else item for item in items) + "]"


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

    def restore(self) -> None:
        """The handlers from before (a node run in a process that goes on: a test, a script)."""
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def init(args: list[str] | None, table: Iterable[Param] = ()) -> tuple[Context, StopFlag]:
    """rclpy.init without rclpy's signal handlers (docs/robot.md), then ours. The double arrays of
    ``table`` given with ``-p`` are read as doubles (:func:`normalise_arrays`); arguments that rcl
    cannot parse raise ParameterError, one line with rcl's reason."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    args = normalise_arrays(args, table)
    context = Context()
    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy.UnknownROSArgsError as exc:
        raise ParameterError(f"cannot read the ROS arguments: unknown ROS arguments {exc}") from None
    except _rclpy.RCLError as exc:
        reason = re.sub(r",? at \S+:\d+", "", str(exc)).removeprefix("failed to initialize rcl: ")
        raise ParameterError(f"cannot read the ROS arguments: {' '.join(reason.split())}") from None
    return context, StopFlag()


EXECUTORS = ("single", "events")


def make_executor(kind: str, context: Context):
    """single: rclpy's SingleThreadedExecutor; events: rclpy.experimental.EventsExecutor, which
    dispatches from C++ with less overhead but cannot pass message info to callbacks (Jazzy)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(node: Node, stop: StopFlag, kind: str = "single", until: Callable[[], bool] = lambda: False) -> None:
    """Spin until a signal arrives, the context shuts down or ``until()`` holds; exceptions from
    callbacks propagate to the caller."""
    executor = make_executor(kind, node.context)
    executor.add_node(node)
    try:
        while not stop and node.context.ok() and not until():
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0)


def run_node(
    name: str,
    table: Iterable[Param],
    args: list[str] | None,
    make: Callable[[Context], Node],
    end: Callable[[Node, str], None],
    *,
    doing: str,
    executor: Callable[[Node], str] = lambda node: "single",
    until: Callable[[Node], bool] = lambda node: False,
    outcome: Callable[[Node], int] = lambda node: 0,
) -> int:
    """The life of one of the package's nodes, the same for all: init with our signal handlers
    (:func:`init`), ``make`` the node, spin it (:func:`spin`) until SIGINT or SIGTERM, the
    context's shutdown or ``until(node)``; then, whatever happened, ``end(node, ended)`` (the
    node's last words: publish zero, write its logs) and destroy it, and shut the context down.

    Returns ``outcome(node)`` after a normal end (0 unless the node says otherwise), 2 for a bad
    parameter (one line), 1 after an exception in ``doing`` (one line and the traceback; ``ended``
    then names it)."""
    try:
        context, stop = init(args, table)
    except ParameterError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    node, code, ended = None, 0, "SIGINT"
    try:
        node = make(context)
        spin(node, stop, executor(node), until=lambda: until(node))
        ended = stop.name() if stop else "context shut down"
        code = outcome(node)
    except ParameterError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        pass  # only before our handlers are installed
    except Exception as exc:
        ended, code = f"error: {type(exc).__name__}: {exc}", 1
        print(f"{name}: error in {doing}, stopping the robot: {exc}", file=sys.stderr)
        traceback.print_exc()
    finally:
        if node is not None:
            try:
                end(node, ended)
            finally:
                node.destroy_node()
        rclpy.try_shutdown(context=context)
        stop.restore()
    return code
