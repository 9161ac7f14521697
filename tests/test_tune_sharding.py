"""The tune objective sharded over two CPU devices equals the unsharded one exactly."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np


def sharded_and_unsharded() -> dict:
    """Both modes' objectives, sharded and not, compared field by field (needs 2 JAX devices)."""
    from controllers import BURGER, IDEAL
    from controllers.starts import ring8
    from controllers.tune import Objective, Space, evaluate, field_robot

    assert jax.device_count() == 2, jax.devices()
    space = Space()
    rng = np.random.default_rng(0)
    # 5 configurations x 3 starts = 15 runs per sample: an odd batch, so the padding is exercised
    z = space.from_unit(rng.uniform(0.3, 0.7, size=(5, space.dim)))
    robots = (IDEAL, field_robot(BURGER).replace(command_latency=0.004, dead_zone=0.002, pose_heading_noise=0.01))
    out = {}
    for mode in ("continuous", "sampling"):
        configs = space.decode(z, mode)
        obj = Objective(starts=ring8()[:3], horizon=2.0, robots=robots, chattering_weight=0.1)
        a = evaluate(dataclasses.replace(obj, shard=True), configs, mode)
        b = evaluate(dataclasses.replace(obj, shard=False), configs, mode)
        for field in ("t_eff", "t_conv", "chattering", "max_u1", "max_u2", "value"):
            x, y = getattr(a, field), getattr(b, field)
            assert np.array_equal(x, y), (mode, field, x, y)
        out[mode] = {"value": a.value.tolist(), "finite": int(np.isfinite(a.t_conv).sum())}
    return out


SCRIPT = (
    "import json, sys; sys.path.insert(0, sys.argv[1]); import lyapopt; lyapopt.configure(); "
    "from test_tune_sharding import sharded_and_unsharded; print(json.dumps(sharded_and_unsharded()))"
)


def test_sharded_and_unsharded_objectives_are_identical():
    """In the test process where it has two devices (lyapopt.configure: one per core), else in a
    process that configure() gives two."""
    if jax.default_backend() == "cpu" and jax.device_count() == 2:
        out = sharded_and_unsharded()
    else:
        env = dict(os.environ, LYAPOPT_CPU_DEVICES="2", JAX_PLATFORMS="cpu")  # configure() asks for 2
        proc = subprocess.run(
            [sys.executable, "-c", SCRIPT, str(Path(__file__).parent)], env=env, capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(out) == {"continuous", "sampling"}
    assert all(len(v["value"]) == 5 for v in out.values())
