"""simulate(shard=True) across two processes (jax.distributed over loopback, CPU): every process
gets the whole batch's metrics, equal to the single-process run."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np

from controllers import GradientGains, Settings, simulate
from lyapopt.candidates import VALPHA

WORKER = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_platforms", "cpu")
    jax.distributed.initialize(coordinator_address=sys.argv[2], num_processes=2, process_id=int(sys.argv[1]))
    import numpy as np
    import lyapopt
    lyapopt.configure(cpu_devices=1)  # float64; one CPU device per process
    from controllers import GradientGains, Settings, simulate
    from lyapopt.candidates import VALPHA
    x0 = np.random.default_rng(0).normal(size=(5, 3)) * 0.3
    m, _ = simulate(Settings(horizon=3.0), x0, V=VALPHA.V, v_params={"alpha": np.ones(5)},
                    gains=GradientGains(0.05, 0.5, 8.0, 2 * np.pi), shard=True)
    print(json.dumps({"devices": jax.device_count(), "path": np.asarray(m.path_length).tolist(),
                      "final_error": np.asarray(m.final_error).tolist()}))
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_gather_the_sharded_result():
    address = f"127.0.0.1:{_free_port()}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", WORKER, str(i), address],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "XLA_FLAGS": ""},  # one CPU device per process
        )
        for i in range(2)
    ]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=180)
        assert p.returncode == 0, err[-2000:]
        outs.append(json.loads(out.strip().splitlines()[-1]))
    x0 = np.random.default_rng(0).normal(size=(5, 3)) * 0.3
    m, _ = simulate(
        Settings(horizon=3.0),
        x0,
        V=VALPHA.V,
        v_params={"alpha": np.ones(5)},
        gains=GradientGains(0.05, 0.5, 8.0, 2 * np.pi),
    )
    for o in outs:
        assert o["devices"] == 2  # one CPU device per process, one global mesh
        assert o["path"] == np.asarray(m.path_length).tolist()
        assert o["final_error"] == np.asarray(m.final_error).tolist()
