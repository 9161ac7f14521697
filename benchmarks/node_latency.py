"""lyapopt-tb3: time from a pose message's arrival to the cmd_vel publish, and the achieved control
rate, at rate_hz 500 and 2000 (target p99 < 1 ms at 500 Hz).

The node runs as its own process in real time (no simulated clock) on loopback with an isolated
ROS_DOMAIN_ID; this script publishes PoseStamped at --pose-hz (motion capture rates) for
--seconds per rate. The node logs, per update, the wall time from the used pose's arrival at the
middleware (rmw's received_timestamp) to the return of publish(); for updates triggered by a
pose (update_on_pose) that is the arrival-to-publish latency. The achieved rate is the number of
timer updates per second of the node's clock. The last line is one JSON object:
{"rate_hz": [500, 2000], "p50_ms": [...], "p99_ms": [...], "achieved_hz": [...], ...}.

    python benchmarks/node_latency.py [--seconds 10] [--pose-hz 240]
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import signal
import sys
import tempfile
import time

import numpy as np

from controllers.field import trial

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "tests"))
from ros_harness import NODE, Driver, Process, isolate  # noqa: E402  (tests/ros_harness.py)


def measure(rate_hz: float, seconds: float, pose_hz: float, executor: str) -> dict:
    """One node at rate_hz, poses at pose_hz for ``seconds``; latencies from its trial CSV."""
    log_dir = tempfile.mkdtemp(prefix="lyapopt-latency-")
    params = {
        "preset": "P1",
        "pose_source": "pose",
        "pose_topic": "/bench/pose",
        "cmd_topic": "/bench/cmd_vel",
        "rate_hz": float(rate_hz),
        "pose_timeout": 1.0,
        "log_dir": log_dir,
        "executor": executor,
    }
    with Driver(
        pose_topic="/bench/pose", cmd_topic="/bench/cmd_vel", clock=False, sim_time=False, raw_commands=True
    ) as d:
        with Process(NODE, params) as node:
            if not d.wait_matched(60):
                raise RuntimeError(f"the node did not come up:\n{node.output()}")
            period, start = 1.0 / pose_hz, time.perf_counter()
            k = 0
            while (now := time.perf_counter()) - start < seconds:
                # a slowly moving pose, like a robot in front of the cameras
                d.pose(-0.5 + 0.01 * (now - start), -0.5, 0.1 * math.sin(now - start))
                k += 1
                time.sleep(max(0.0, start + k * period - time.perf_counter()))
            if node.stop(signal.SIGINT) != 0:
                raise RuntimeError(node.output())
        received = d.raw_commands
    log = trial.read_trial(glob.glob(f"{log_dir}/trial-*.csv")[0]).columns
    on_pose = log["source"] == "pose"
    timer = log["source"] == "timer"
    latency = log["pose_age_ms"][on_pose]
    ticks = log["stamp"][timer]
    achieved = (len(ticks) - 1) / (ticks[-1] - ticks[0])
    return {
        "executor": executor,
        "rate_hz": rate_hz,
        "poses_sent": k,
        "pose_updates": int(on_pose.sum()),
        "timer_updates": int(timer.sum()),
        "commands_received": received,
        "p50_ms": float(np.percentile(latency, 50)),
        "p99_ms": float(np.percentile(latency, 99)),
        "max_ms": float(latency.max()),
        "achieved_hz": float(achieved),
        "timer_period_p99_ms": float(np.percentile(np.diff(ticks), 99) * 1e3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per rate (default 10)")
    parser.add_argument("--pose-hz", type=float, default=240.0, help="pose messages per second (default 240)")
    parser.add_argument("--rates", type=float, nargs="+", default=[500.0, 2000.0])
    parser.add_argument(
        "--executors",
        nargs="+",
        default=["single", "events"],
        choices=["single", "events"],
        help="node executors to run",
    )
    args = parser.parse_args()
    isolate()
    results = [measure(rate, args.seconds, args.pose_hz, ex) for ex in args.executors for rate in args.rates]
    print(
        f"{'executor':>8} {'rate_hz':>8} {'p50_ms':>8} {'p99_ms':>8} {'max_ms':>8} {'achieved_hz':>12} {'timer p99 (ms)':>15} {'pose updates':>13}"
    )
    for r in results:
        print(
            f"{r['executor']:>8} {r['rate_hz']:8g} {r['p50_ms']:8.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f} {r['achieved_hz']:12.1f} "
            f"{r['timer_period_p99_ms']:15.3f} {r['pose_updates']:13d}"
        )
    summary = {
        "executor": [r["executor"] for r in results],
        "rate_hz": [r["rate_hz"] for r in results],
        "p50_ms": [round(r["p50_ms"], 4) for r in results],
        "p99_ms": [round(r["p99_ms"], 4) for r in results],
        "achieved_hz": [round(r["achieved_hz"], 1) for r in results],
        "pose_hz": args.pose_hz,
        "seconds": args.seconds,
        "target": "p99_ms < 1 at 500 Hz",
        "met": {r["executor"]: r["p99_ms"] < 1.0 for r in results if r["rate_hz"] == 500.0},
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
