"""Reading a recorded trial from a rosbag2 file (MCAP or SQLite) with the pure-Python ``rosbags``
package (ROBOT.md, "Recording"): the poses (nav_msgs/Odometry or geometry_msgs/PoseStamped) and
the velocity commands (geometry_msgs/Twist or TwistStamped). No ROS installation needed."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .convert import yaw_from_quaternion

POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped")
CMD_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist")


class BagTrial(NamedTuple):
    """Poses (px, py, yaw) in the pose frame and commands (u1, u2), with times in ns: the header
    stamp where the message has one, else the time the message was recorded."""

    pose_topic: str
    t_pose: np.ndarray  # (N,) int64 ns
    pose: np.ndarray  # (N, 3)
    cmd_topic: str
    t_cmd: np.ndarray  # (M,) int64 ns
    u: np.ndarray  # (M, 2)


def is_bag(path: str) -> bool:
    """A rosbag2 folder (metadata.yaml) or a .mcap / .db3 file."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").exists()) or p.suffix in (".mcap", ".db3")


def _stamp(msg, fallback: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return fallback
    ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
    return ns if ns > 0 else fallback


def _pick(connections, types: tuple[str, ...], topic: str | None, what: str):
    if topic is not None:
        found = [c for c in connections if c.topic == topic]
        if not found:
            raise ValueError(
                f"--{what}-topic: the bag has no topic {topic!r}; it has {sorted({c.topic for c in connections})}"
            )
        if found[0].msgtype not in types:
            raise ValueError(
                f"--{what}-topic: {topic} is a {found[0].msgtype}, expected one of {', '.join(types)}"
            )
        return found
    found = [c for c in connections if c.msgtype in types]
    topics = sorted({c.topic for c in found})
    if len(topics) != 1:
        raise ValueError(
            f"--{what}-topic: the bag has {len(topics)} topics of type {' or '.join(types)} ({topics}); name one"
        )
    return [c for c in found if c.topic == topics[0]]


def read_bag(path: str, pose_topic: str | None = None, cmd_topic: str | None = None) -> BagTrial:
    """Poses and commands of a rosbag2 recording; ValueError says which topic is missing."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ValueError(
            "reading rosbag2 files needs the rosbags package: pip install 'lyapopt[deploy]'"
        ) from None
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    if not (folder / "metadata.yaml").exists():
        raise ValueError(f"{path}: not a rosbag2 recording (no metadata.yaml in {os.fspath(folder)!r})")
    with AnyReader([folder], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        poses = _pick(reader.connections, POSE_TYPES, pose_topic, "pose")
        cmds = _pick(reader.connections, CMD_TYPES, cmd_topic, "cmd")
        t_pose, pose, t_cmd, u = [], [], [], []
        for conn, logged, raw in reader.messages(connections=poses + cmds):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn in poses:
                pp = msg.pose.pose if conn.msgtype == POSE_TYPES[0] else msg.pose
                q = pp.orientation
                t_pose.append(_stamp(msg, logged))
                pose.append((pp.position.x, pp.position.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)))
            else:
                twist = getattr(msg, "twist", msg)
                t_cmd.append(_stamp(msg, logged))
                u.append((twist.linear.x, twist.angular.z))
    if not pose or not u:
        raise ValueError(
            f"{path}: {len(pose)} poses on {poses[0].topic} and {len(u)} commands on {cmds[0].topic}; need both"
        )
    order_p, order_c = np.argsort(t_pose, kind="stable"), np.argsort(t_cmd, kind="stable")
    return BagTrial(
        poses[0].topic,
        np.asarray(t_pose, np.int64)[order_p],
        np.asarray(pose, float)[order_p],
        cmds[0].topic,
        np.asarray(t_cmd, np.int64)[order_c],
        np.asarray(u, float)[order_c],
    )
