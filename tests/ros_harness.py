"""Running the nodes for tests and benchmarks, as launch_testing would (it has no wheels, docs/robot.md):
node processes with an isolated ROS environment, ``Driver``, an in-process rclpy node that
plays the robot (publishes /clock and poses, records the commands), and ``Operator``, one that
plays the person at RViz (sends goals, records the node's state topic).

Isolation (docs/robot.md): ROS_DOMAIN_ID derived from the process id, discovery on localhost only.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from typing import Any

NODE = "lyapopt_tb3.node"
EXCITE = "lyapopt_tb3.excite"
SIM = "lyapopt_tb3.sim"
_LIMIT_SHIM = (
    "import os, resource, sys; n = int(sys.argv[1]); resource.setrlimit(resource.RLIMIT_FSIZE, (n, n)); "
    "os.execv(sys.executable, [sys.executable, *sys.argv[2:]])"
)


def domain_id(pid: int | None = None) -> int:
    """A ROS_DOMAIN_ID in 1..100 from the process id: runs side by side do not talk to each other."""
    return 1 + (os.getpid() if pid is None else pid) % 100


def isolate(environ: dict[str, str] | None = None) -> dict[str, str]:
    """Set (in ``environ``, default os.environ) what keeps ROS traffic on this machine and this run;
    call before rclpy is initialised. Returns the environment."""
    env = os.environ if environ is None else environ
    env.setdefault("ROS_DOMAIN_ID", str(domain_id()))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ros_value(value: Any) -> str:
    """A parameter value as ``-p name:=value`` wants it (doubles always with a point)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(ros_value(float(v)) for v in value) + "]"
    return str(value)


def ros_args(params: dict[str, Any], params_file: str | None = None) -> list[str]:
    args = ["--ros-args"]
    if params_file:
        args += ["--params-file", params_file]
    for name, value in params.items():
        args += ["-p", f"{name}:={ros_value(value)}"]
    return args


class Process:
    """A node in its own process; stdout and stderr go to files, read with ``output()``."""

    def __init__(
        self,
        module: str,
        params: dict[str, Any],
        *,
        params_file: str | None = None,
        file_size_limit: int | None = None,
        **popen: Any,
    ) -> None:
        """``file_size_limit`` (bytes, RLIMIT_FSIZE): writes past it fail with EFBIG, as on a full
        disk; set by a small exec shim rather than preexec_fn, which is unsafe in threaded parents."""
        self._out = tempfile.TemporaryFile()
        python = [sys.executable]
        if file_size_limit is not None:
            python += ["-c", _LIMIT_SHIM, str(file_size_limit)]
        self.argv = [*python, "-m", module, *ros_args(params, params_file)]
        self.proc = subprocess.Popen(
            self.argv, stdout=self._out, stderr=subprocess.STDOUT, env=isolate(dict(os.environ)), **popen
        )

    def send(self, sig: int = signal.SIGINT) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def wait(self, timeout: float = 20.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        self.send(sig)
        return self.wait(timeout)

    def output(self) -> str:
        self._out.flush()
        self._out.seek(0)
        return self._out.read().decode(errors="replace")

    def wait_for(self, text: str, timeout: float) -> bool:
        """Until ``text`` appears in the output, the process ends, or the timeout (s)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in self.output():
                return True
            if self.proc.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    def __enter__(self) -> Process:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._out.close()


class _InProcess:
    """An in-process rclpy node (``self.node`` in ``self.context``) spun by a thread of its own;
    closed with its context."""

    def _start_spinning(self) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while self.context.ok():
                self._executor.spin_once(timeout_sec=0.02)
        except ExternalShutdownException:
            pass
        except Exception:  # context invalidated during shutdown
            if self.context.ok():
                raise

    def close(self) -> None:
        import rclpy

        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5)
        self._executor.shutdown(timeout_sec=0)
        self.node.destroy_node()

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Driver(_InProcess):
    """An in-process rclpy node playing the robot: publishes /clock (simulated time), poses
    (PoseStamped, best effort as motion capture) and records every velocity command with the
    time it arrived (simulated, ns) and its content."""

    def __init__(
        self,
        *,
        pose_topic: str = "/pose",
        cmd_topic: str = "/cmd_vel",
        stamped: bool = True,
        clock: bool = True,
        sim_time: bool | None = None,
        raw_topics: dict[str, Any] | None = None,
        raw_commands: bool = False,
    ) -> None:
        """``clock``: publish /clock (``clock()``); else, with ``sim_time`` (default: not clock),
        follow someone else's, or with sim_time False use wall time. ``raw_topics``
        {topic: (type, qos)} are recorded as serialized CDR with their arrival time."""
        isolate()
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from lyapopt_tb3._ros import RELIABLE
        from rclpy.context import Context
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        from rclpy.parameter import Parameter

        follow = (
            [Parameter("use_sim_time", value=True)] if (not clock if sim_time is None else sim_time) else []
        )
        self.node = rclpy.create_node("lyapopt_test_driver", context=self.context, parameter_overrides=follow)
        reliable = RELIABLE
        self._clock_pub = self.node.create_publisher(Clock, "/clock", reliable) if clock else None
        self._pose_pub = self.node.create_publisher(PoseStamped, pose_topic, qos_profile_sensor_data)
        self._PoseStamped, self._Clock = PoseStamped, Clock
        self.commands: list[tuple[int, float, float, int]] = []  # (sim ns at arrival, u1, u2, stamp ns)
        self.now_ns = 0
        self._lock = threading.Lock()
        # raw: commands are counted as bytes, unparsed (the benchmark's light robot)
        self._cmd_sub = self.node.create_subscription(
            TwistStamped if stamped else Twist,
            cmd_topic,
            self._on_cmd_raw if raw_commands else self._on_cmd,
            reliable,
            raw=raw_commands,
        )
        self.raw_commands = 0
        self.raw: dict[str, list[tuple[int, bytes]]] = {}
        self._raw_subs = {}
        for topic, (msg_type, qos) in (raw_topics or {}).items():
            self.raw[topic] = []
            self._raw_subs[topic] = self.node.create_subscription(
                msg_type, topic, self._raw_callback(topic), qos, raw=True
            )
        self._start_spinning()

    def _on_cmd(self, msg) -> None:
        twist = getattr(msg, "twist", msg)
        stamp = (
            msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec if hasattr(msg, "header") else -1
        )
        with self._lock:
            self.commands.append((self._stamp_of_arrival(), twist.linear.x, twist.angular.z, stamp))

    def _on_cmd_raw(self, data: bytes) -> None:
        self.raw_commands += 1

    def _raw_callback(self, topic: str) -> Callable:
        def record(data: bytes) -> None:
            with self._lock:
                self.raw[topic].append((self._stamp_of_arrival(), data))

        return record

    def _stamp_of_arrival(self) -> int:
        return self.node.get_clock().now().nanoseconds if self._clock_pub is None else self.now_ns

    def clock(self, t_ns: int) -> None:
        """Publish /clock = t_ns."""
        self.now_ns = t_ns
        msg = self._Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self._clock_pub.publish(msg)

    def pose(self, x: float, y: float, yaw: float, stamp_ns: int | None = None) -> None:
        msg = self._PoseStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
            self._stamp_of_arrival() if stamp_ns is None else stamp_ns, 1_000_000_000
        )
        msg.header.frame_id = "world"
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
        self._pose_pub.publish(msg)

    def wait_matched(self, timeout: float = 30.0) -> bool:
        """Until the node under test has subscribed to our poses and publishes commands to us."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self._pose_pub.get_subscription_count() > 0 and self._cmd_sub.get_publisher_count() > 0:
                return True
            time.sleep(0.05)
        return False

    def wait_publisher(self, topic: str, timeout: float = 30.0) -> bool:
        """Until a publisher of a recorded topic has been discovered (nothing is lost before)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self._raw_subs[topic].get_publisher_count() > 0:
                return True
            time.sleep(0.02)
        return False

    def write_bag(self, folder, types: dict[str, str]) -> str:
        """The recorded raw topics ({topic: message type name}) as a rosbag2 (MCAP) in ``folder``,
        each message at its arrival time, as ros2 bag record would write them; the .mcap path."""
        from pathlib import Path

        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        with self._lock:
            raw = {topic: list(self.raw[topic]) for topic in types}
        with Writer(Path(folder), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            for topic, msgtype in types.items():
                conn = writer.add_connection(topic, msgtype, typestore=store)
                for stamp, data in raw[topic]:
                    writer.write(conn, stamp, data)
        return str(next(Path(folder).glob("*.mcap")))

    def received(self) -> list[tuple[int, float, float, int]]:
        with self._lock:
            return list(self.commands)

    def wait_commands(self, n: int, timeout: float = 5.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if len(self.commands) >= n:
                return True
            time.sleep(0.002)
        return False



class Operator(_InProcess):
    """An in-process rclpy node playing the operator: publishes goals (geometry_msgs/PoseStamped,
    reliable, as RViz's "2D Goal Pose") and records the node's state (std_msgs/String, reliable,
    transient local: the state at subscription arrives too)."""

    def __init__(self, *, goal_topic: str = "/goal_pose", state_topic: str = "/lyapopt_tb3/state") -> None:
        isolate()
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from lyapopt_tb3._ros import RELIABLE
        from lyapopt_tb3.node import STATE_QOS
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import String

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("lyapopt_test_operator", context=self.context)
        self._PoseStamped = PoseStamped
        self._goal_pub = self.node.create_publisher(PoseStamped, goal_topic, RELIABLE)
        self.states: list[tuple[float, str]] = []  # (time.monotonic() at arrival, state)
        self._lock = threading.Lock()
        self._state_sub = self.node.create_subscription(String, state_topic, self._on_state, STATE_QOS)
        self._start_spinning()

    def _on_state(self, msg) -> None:
        with self._lock:
            self.states.append((time.monotonic(), msg.data))

    def goal(self, x: float, y: float, yaw: float, frame_id: str) -> None:
        msg = self._PoseStamped()
        msg.header.frame_id = frame_id
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
        self._goal_pub.publish(msg)

    def wait_matched(self, timeout: float = 60.0) -> bool:
        """Until the node subscribes to our goals and publishes its state to us."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self._goal_pub.get_subscription_count() > 0 and self._state_sub.get_publisher_count() > 0:
                return True
            time.sleep(0.05)
        return False

    def history(self) -> list[str]:
        """The states received, in order."""
        with self._lock:
            return [s for _, s in self.states]

    def state(self) -> str | None:
        with self._lock:
            return self.states[-1][1] if self.states else None

    def wait_state(self, state: str, timeout: float, after: int = 0) -> bool:
        """Until ``state`` is received as the ``after``-th state or later (0: any)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if state in self.history()[after:]:
                return True
            time.sleep(0.02)
        return False

