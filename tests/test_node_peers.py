"""A tuned peer's file run by the robot node (docs/deploy.md, "Running a peer"): the node's
parameters resolved from examples/peers/*.json, its update against the simulator's run of the
same controller (1e-12), the parameters it refuses, and compare's re-simulation of its trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lyapopt_tb3.law import LawState, make_update
from lyapopt_tb3.params import ParameterError, resolve

from controllers.field.comparison import recorded_config, resimulate
from controllers.profiles import IDEAL
from controllers.settings import controller_settings
from controllers.simulator import simulate
from controllers.spec import ControllerSpec, load_peer
from controllers.starts import ring8
from lyapopt.vfile import VFileError

ROOT = Path(__file__).resolve().parents[1]
PEERS = ROOT / "examples" / "peers"


def _simulated(spec: ControllerSpec, x0, horizon: float, plant=IDEAL):
    """The simulator's run of the peer on ``plant`` (noise-free: the law sees the true pose), logged
    at every update: (metrics, t, true pose, raw command, published command)."""
    settings = controller_settings(spec, plant, horizon, block=1, log=True)
    gains = type(spec.gains)(*(np.array([g]) for g in spec.gains))
    m, tr = simulate(settings, np.asarray([x0], float), gains=gains)
    t, x, u_raw, u = (np.asarray(a)[0] for a in (tr.t, tr.x, tr.u_raw, tr.u_published))
    return m, t, x, u_raw, u


@pytest.mark.parametrize("law, stops", [("graceful", True), ("astolfi", False)])
def test_the_node_runs_a_peer_file_update_for_update(law, stops):
    """The node resolved from the peer file alone runs the file's law, gains, period, tolerances,
    stop rule and profile; on the Burger's own profile, over the simulator's poses and times, its
    raw and published commands equal the simulator's to 1e-12 and it stops at the simulator's
    update. From ring8's fifth start the tuned graceful law stops; Astolfi's tuned law rests a few
    millimetres off without noise (docs/results.md, "Laws, each tuned"), and the node never stops either."""
    path = str(PEERS / f"{law}.json")
    config = resolve({"spec": path}, environ={})
    spec = load_peer(path)
    assert config.spec == spec and config.law.controller == spec.controller(None) and config.v_doc is None
    m, t, x, u_raw, u = _simulated(spec, ring8()[4], 10.0, spec.profile)
    assert np.isfinite(float(m.t_stop[0])) == stops
    update, state, out = make_update(config.law), LawState(), []
    for k in range(len(t)):
        state, up = update(state, x[k], float(t[k]))
        out.append((*up.u_raw, *up.u, up.reached))
    out = np.array(out)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12 * np.max(np.abs(u_raw))
    assert np.max(np.abs(out[:, 2:4] - u)) <= 1e-12
    first = np.flatnonzero(out[:, 4])
    if stops:
        assert first.size == 1 and t[first[0]] == pytest.approx(float(m.t_stop[0]), abs=1e-12)
    else:
        assert first.size == 0


def test_a_peer_trial_is_resimulated_from_its_header():
    """compare's re-simulation of a peer trial (the header ``recorded_config`` writes, V None)
    is the simulator's run of the file's controller on the same plant."""
    spec = load_peer(str(PEERS / "graceful.json"))
    config = recorded_config(spec=str(PEERS / "graceful.json"), rate_hz=1.0 / spec.period)
    assert config["V"] is None and config["controller"] == spec.to_json()
    metrics, run = resimulate(config, ring8()[4], 10.0, spec.profile)
    m, *_ = _simulated(spec, ring8()[4], 10.0, spec.profile)
    assert metrics["t_conv"] == float(m.t_conv[0]) and np.isfinite(metrics["t_conv"])


def test_the_node_refuses_the_gradient_laws_parameters_for_a_peer():
    path = str(PEERS / "aicardi.json")
    for name, value in (("gamma", 1.0), ("mode", "continuous"), ("estimator_gain", 0.5), ("saturation", "clip")):
        with pytest.raises(ParameterError, match=rf"parameter '{name}' is the gradient law's: .* runs the aicardi law"):
            resolve({"spec": path, name: value}, environ={})
    config = resolve({"spec": path, "rate_hz": 100.0, "tol_position": 0.01, "stop": "published"}, environ={})
    assert (config.spec.period, config.spec.tol_position, config.spec.stop.immediate) == (0.01, 0.01, True)
    assert config.spec.gains == load_peer(path).gains


def test_a_bad_peer_file_names_its_field(tmp_path):
    import json

    doc = json.loads((PEERS / "astolfi.json").read_text())
    for change, message in (
        ({"k_beta": 1.5}, r"fields 'controller' \(astolfi gains\): need k_rho > 0, k_alpha > k_rho and k_beta < 0"),
        ({"k_rho": "fast"}, r"field 'controller.k_rho' must be a finite number"),
        ({"gamma": 1.0}, r"field 'controller' has unknown keys \['gamma'\] for law 'astolfi'"),
        ({"law": "pid"}, r"field 'controller.law' must be one of gradient, astolfi, aicardi, graceful"),
    ):
        path = tmp_path / "peer.json"
        path.write_text(json.dumps({**doc, "controller": {**doc["controller"], **change}}))
        with pytest.raises(VFileError, match=message):
            load_peer(str(path))
        with pytest.raises(ParameterError, match="parameter 'spec': .*peer.json: .*" + message):
            resolve({"spec": str(path)}, environ={})
