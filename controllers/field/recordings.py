"""Recorded robot runs without ROS (docs/identify.md, "Recordings"): the poses and the velocity
commands of a node trial CSV (``controllers.field.trial``), a rosbag2 folder (SQLite or MCAP storage)
or a bare ``.mcap`` file with no metadata.yaml beside it.

Bags are read with the pure-Python ``rosbags`` package, imported only when a bag is read (never
rclpy). Poses: nav_msgs/Odometry or geometry_msgs/PoseStamped; commands: geometry_msgs/Twist or
TwistStamped. Topics of other types, including types with no known definition (gazebo_msgs/...),
are listed in ``Recording.skipped`` and never deserialised.

Times: the header stamps when both streams carry non-zero stamps and these overlap in time (one
clock; a message with a zero stamp then takes its recording time); otherwise the recording times
of both streams (a Twist has no header, and its recording time is not on a Gazebo odometry's
simulated clock).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError

from ..frames import yaw_of_quaternion

POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped")
CMD_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist")


class Recording(NamedTuple):
    """Poses (px, py, yaw) in the recording's frame and commands (u1, u2), times in ns (int64),
    both sorted by time. ``clock``: "header" or "recorded" (see the module docstring); for a
    trial CSV, "node" (the node's clock) and poses are the goal-frame states the node used.
    ``config``: a trial CSV's parameter line (else None). ``skipped``: (topic, type) of the
    topics not read."""

    kind: str  # "csv" | "rosbag2" | "mcap"
    pose_topic: str
    t_pose: np.ndarray  # (N,) int64 ns
    pose: np.ndarray  # (N, 3)
    cmd_topic: str
    t_cmd: np.ndarray  # (M,) int64 ns
    u: np.ndarray  # (M, 2)
    clock: str = "header"
    config: dict[str, Any] | None = None
    skipped: tuple[tuple[str, str], ...] = ()


def yaw_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """Rotation about z of a unit quaternion, rad in (-pi, pi] (``controllers.frames.yaw_of_quaternion``)."""
    return float(yaw_of_quaternion(qx, qy, qz, qw))


def is_bag(path: str) -> bool:
    """A rosbag2 folder (metadata.yaml) or a .mcap / .db3 file."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").exists()) or p.suffix in (".mcap", ".db3")


def read_recording(path: str, pose_topic: str | None = None, cmd_topic: str | None = None) -> Recording:
    """A trial CSV, a rosbag2 folder or a .mcap / .db3 file; InputError says what is missing."""
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file or folder")
    if is_bag(path) or os.path.isdir(path):
        return read_bag(path, pose_topic, cmd_topic)
    return read_trial_csv(path)


def read_trial_csv(path: str) -> Recording:
    """A node trial CSV as a recording: the published u at the node's stamp of each update, and
    the states x (goal frame) once per pose the node received (the first update that used it;
    the node runs faster than its poses arrive, and repeating a held pose would look like a
    robot that stops and jumps; a pose that never changes is kept at the first and the last)."""
    from .trial import read_trial

    try:
        log = read_trial(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None
    except ValueError as exc:
        raise InputError(str(exc)) from None
    c = log.columns
    t = np.round(c["stamp"] * 1e9).astype(np.int64)
    pose = np.stack([c["x1"], c["x2"], c["x3"]], axis=1)
    u = np.stack([c["u1"], c["u2"]], axis=1)
    fresh = np.concatenate([[True], np.any(pose[1:] != pose[:-1], axis=1)])
    if fresh.sum() == 1:  # the pose never changed: it was there at the last update as well
        fresh[-1] = True
    topic = str(log.config.get("pose_topic", "x")), str(log.config.get("cmd_topic", "u"))
    return Recording("csv", topic[0], t[fresh], pose[fresh], topic[1], t.copy(), u, "node", log.config)


def _pick(connections, types: tuple[str, ...], topic: str | None, what: str) -> list:
    if topic is not None:
        found = [c for c in connections if c.topic == topic]
        if not found:
            raise InputError(
                f"--{what}-topic: the recording has no topic {topic!r}; it has {sorted({c.topic for c in connections})}"
            )
        if found[0].msgtype not in types:
            raise InputError(f"--{what}-topic: {topic} is a {found[0].msgtype}, expected one of {', '.join(types)}")
        return found
    found = [c for c in connections if c.msgtype in types]
    topics = sorted({c.topic for c in found})
    if not topics:
        noun = "poses" if what == "pose" else "commands"
        raise InputError(
            f"the recording has no {noun}: no topic of type {' or '.join(types)} "
            f"(it has {sorted({f'{c.topic} ({c.msgtype})' for c in connections})})"
        )
    if len(topics) != 1:
        raise InputError(
            f"--{what}-topic: the recording has {len(topics)} topics of type {' or '.join(types)} ({topics}); name one"
        )
    return [c for c in found if c.topic == topics[0]]


def _open(p: Path):
    """A rosbags reader with ``connections`` and ``messages(connections)``: the rosbag2 Reader for
    a folder, the storage plugin's own reader for a bare file (no metadata.yaml needed)."""
    if p.is_dir():
        if not (p / "metadata.yaml").exists():
            raise InputError(f"{p}: a folder but not a rosbag2 recording (no metadata.yaml)")
        from rosbags.rosbag2 import Reader

        return Reader(p)
    if p.suffix == ".mcap":
        from rosbags.rosbag2.storage_mcap import McapReader

        return McapReader(p)
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    return Sqlite3Reader(p)


def _typestore(connections, wanted):
    """The Jazzy type store, plus the types whose definitions the recording embeds (for the
    topics read); a definition rosbags cannot parse is ignored."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for c in connections:
        if c not in wanted or c.msgtype in store.fielddefs:
            continue
        msgdef = getattr(c, "msgdef", None)
        try:
            if msgdef is None or msgdef.format == MessageDefinitionFormat.NONE:
                continue
            if msgdef.format == MessageDefinitionFormat.MSG:
                store.register(get_types_from_msg(msgdef.data, c.msgtype))
            else:
                store.register(get_types_from_idl(msgdef.data))
        except Exception:  # noqa: BLE001  (an unparsable definition of a topic we only skip)
            continue
    return store


def _stamp(msg) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return 0
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _times(rows: dict[str, list]) -> tuple[np.ndarray, np.ndarray, str]:
    """The poses' and the commands' times (ns) and their clock: the header stamps where both
    topics have stamps whose spans overlap or lie within 1 s of each other (a message without a
    stamp takes its recording time), else the recording times."""
    tp, tc = np.asarray(rows["tp"], np.int64), np.asarray(rows["tc"], np.int64)
    sp, sc = tp[tp > 0], tc[tc > 0]
    one_clock = sp.size > 0 and sc.size > 0 and max(sp.min(), sc.min()) <= min(sp.max(), sc.max()) + 10**9
    clock = "header" if one_clock else "recorded"
    lp, lc = np.asarray(rows["lp"], np.int64), np.asarray(rows["lc"], np.int64)
    if one_clock:  # a message without a stamp takes its recording time
        tp, tc = np.where(tp > 0, tp, lp), np.where(tc > 0, tc, lc)
    else:
        tp, tc = lp, lc
    return tp, tc, clock


def read_bag(path: str, pose_topic: str | None = None, cmd_topic: str | None = None) -> Recording:
    """Poses and commands of a rosbag2 recording (folder or bare file)."""
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise InputError("reading rosbag2 files needs the rosbags package: pip install 'lyapopt[deploy]'") from None
    from rosbags.rosbag2 import ReaderError

    p = Path(path)
    kind = "rosbag2" if p.is_dir() else p.suffix.lstrip(".")
    reader = _open(p)
    try:
        reader.open()
    except ReaderError as exc:
        raise InputError(f"{path}: not a readable rosbag2 recording: {exc}") from None
    try:
        connections = list(reader.connections)
        poses = _pick(connections, POSE_TYPES, pose_topic, "pose")
        cmds = _pick(connections, CMD_TYPES, cmd_topic, "cmd")
        store = _typestore(connections, poses + cmds)
        skipped = tuple(sorted({(c.topic, c.msgtype) for c in connections if c not in poses + cmds}))
        rows: dict[str, list] = {"tp": [], "lp": [], "p": [], "tc": [], "lc": [], "u": []}
        pose_name = poses[0].topic
        for conn, logged, raw in reader.messages(connections=poses + cmds):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == pose_name:
                pp = msg.pose.pose if conn.msgtype == POSE_TYPES[0] else msg.pose
                q = pp.orientation
                rows["tp"].append(_stamp(msg))
                rows["lp"].append(logged)
                rows["p"].append((pp.position.x, pp.position.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)))
            else:
                twist = getattr(msg, "twist", msg)
                rows["tc"].append(_stamp(msg))
                rows["lc"].append(logged)
                rows["u"].append((twist.linear.x, twist.angular.z))
    finally:
        reader.close()
    if not rows["p"] or not rows["u"]:
        missing = "poses" if not rows["p"] else "commands"
        raise InputError(
            f"{path}: the recording has no {missing}: {len(rows['p'])} messages on {poses[0].topic}, "
            f"{len(rows['u'])} on {cmds[0].topic}"
        )
    tp, tc, clock = _times(rows)
    op, oc = np.argsort(tp, kind="stable"), np.argsort(tc, kind="stable")
    return Recording(
        kind,
        poses[0].topic,
        tp[op],
        np.asarray(rows["p"], float)[op],
        cmds[0].topic,
        tc[oc],
        np.asarray(rows["u"], float)[oc],
        clock,
        None,
        skipped,
    )
