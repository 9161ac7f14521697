"""tune's sos space (controllers/tune/space.py, "The sos family"): V = x^T P x + sum_k d_k^2 m_k(x)^2
over the six degree-2 monomials, within kappa_max by construction, decoded to the sos family's
L and eps; and ``--init`` from a lateral file (its c dropped)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.tune import Space
from controllers.tune.space import QUARTIC_FRACTION, QUARTIC_RADIUS_SQ, lateral_c_max
from lyapopt.candidates import QUADRATIC
from lyapopt.candidates.polynomial import monomial_exponents, monomials
from lyapopt.domain import Box
from lyapopt.optimize.regularity import measured_constraint


def test_the_sos_space_is_the_quadratic_plus_weighted_squared_monomials_within_kappa():
    """Every point: V(x) = x^T P x + sum_k d_k^2 m_k(x)^2 + eps ||m(x)||^2 with P the quadratic
    space's (same coordinates), d_k^2 = f_k c_max / 3; kappa as measured on X within kappa_max
    (the largest quartic weights and the tightest P included)."""
    space = Space(kappa_max=16.0, quartic=True)
    quadratic = Space(kappa_max=16.0)
    assert space.dim == 15 and space.family.name == "sos" and space.family.options == {"degree": 2}
    rng = np.random.default_rng(5)
    u = rng.uniform(size=(6, space.dim))
    u[:2, 9:] = 1.0  # the largest quartic weights
    u[0, :3] = (0.0, 1.0, 0.5)  # the tightest P: l_min = 1 / kappa_max
    c = space.decode(space.from_unit(u), "continuous")
    q = quadratic.decode(quadratic.from_unit(u[:, :9]), "continuous")
    exps = monomial_exponents(3, 2)
    x = rng.normal(size=(5, 3)) * 0.5
    for i in range(len(u)):
        params = {k: np.asarray(v[i]) for k, v in c.v_params.items()}
        P = np.asarray(QUADRATIC.matrix({k: v[i] for k, v in q.v_params.items()}))
        lam = np.linalg.eigvalsh(P)
        d2 = np.exp(space.from_unit(u[i])[9:]) * float(lateral_c_max(lam.min(), 16.0)) / QUARTIC_RADIUS_SQ
        for xi in x:
            m = np.asarray(monomials(xi, exps))
            want = xi @ P @ xi + d2 @ m[3:] ** 2 + params["eps"] * (m @ m)
            assert float(space.family.V(params, xi)) == pytest.approx(want, rel=1e-12)
        got = measured_constraint(space.family, params, Box.cube(1.0, 3), 16.0, per_axis=21)
        assert got["satisfied"], (i, got)
    assert np.exp(space.bounds()[9:, 1]) == pytest.approx(QUARTIC_FRACTION[1])


def test_init_takes_a_lateral_file_into_the_sos_space_without_its_c():
    """``tune --family sos --init examples/tuned.json``: the point of the file's P and gains with
    the smallest quartic weights, so the search starts from the shipped V less its lateral term."""
    from controllers.spec import file_spec
    from lyapopt import vfile
    from lyapopt_cli._tune_options import start_point

    space = Space(quartic=True)
    z, stop = start_point("examples/tuned.json", space)
    vf = vfile.load("examples/tuned.json")
    spec = file_spec(vf)
    assert stop == spec.stop
    c = space.decode(z, "continuous")
    L = np.asarray(c.v_params["L"][0])
    P = np.asarray(QUADRATIC.matrix({k: v for k, v in vf.params.items() if k != "c"}))
    np.testing.assert_allclose(L[:3, :3] @ L[:3, :3].T, P / np.linalg.eigvalsh(P)[-1], rtol=1e-9, atol=1e-12)
    assert float(c.gamma[0]) == pytest.approx(spec.gains.gamma, rel=1e-12)
    np.testing.assert_allclose(np.exp(z[9:]), QUARTIC_FRACTION[0], rtol=1e-12)


def test_the_law_tables_family_rows_are_the_tuned_family_files():
    """benchmarks/records/law_table.json's rows of the gradient law with another V family run
    examples/families/NAME.json, each a V file of that family within its kappa bound, tuned on the
    shipped file's objective (its stop rule: --init examples/tuned.json, tuned before the rule's
    look again at rest; the table runs every row under the shipped rule, benchmarks/law_table.py)."""
    import json
    from pathlib import Path

    from controllers.spec import file_spec
    from lyapopt import vfile

    root = Path(__file__).resolve().parents[1]
    record = json.loads((root / "benchmarks" / "records" / "law_table.json").read_text())
    shipped = file_spec(vfile.load(str(root / "examples" / "tuned.json")))
    for name in ("sos", "quadratic"):
        rows = [r for r in record["rows"] if r["law"] == f"gradient, {name} V (tuned)"]
        assert [r["starts"] for r in rows] == ["ring32", "held-out"]
        assert {r["V"] for r in rows} == {f"examples/families/{name}.json"}
        vf = vfile.load(str(root / rows[0]["V"]))
        assert vf.family.name == name and vf.constraint["satisfied"] and vf.constraint["kappa_max"] == 40.0
        assert file_spec(vf).stop == shipped.stop._replace(settle=0.0)
        assert "--init examples/tuned.json" in vf.raw["provenance"]["command"]


def test_the_node_runs_the_sos_file_as_the_simulator_does():
    """The robot node resolved from examples/families/sos.json alone rebuilds its V (family sos,
    degree 2) and, over 2 s of the simulator's poses on the file's own profile, publishes the
    simulator's commands to 1e-12."""
    from lyapopt_tb3.law import LawState, make_update
    from lyapopt_tb3.params import resolve

    from controllers.settings import controller_settings
    from controllers.simulator import simulate
    from controllers.spec import file_spec
    from lyapopt import vfile

    path = "examples/families/sos.json"
    config = resolve({"spec": path}, environ={})
    vf = vfile.load(path)
    spec = file_spec(vf)
    assert config.spec == spec and config.v_doc["family"] == "sos"
    settings = controller_settings(spec, spec.profile, 2.0, block=1, log=True)
    params = {k: np.asarray(v)[None] for k, v in vf.params.items()}
    _, tr = simulate(settings, np.array([[-0.5, 0.3, 0.2]]), V=vf.family.V, v_params=params, gains=spec.gains)
    t, x, u_raw, u = (np.asarray(a)[0] for a in (tr.t, tr.x, tr.u_raw, tr.u_published))
    update, state, out = make_update(config.law), LawState(), []
    for k in range(len(t)):
        state, up = update(state, x[k], float(t[k]))
        out.append((*up.u_raw, *up.u))
    out = np.array(out)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12 * np.max(np.abs(u_raw))
    assert np.max(np.abs(out[:, 2:4] - u)) <= 1e-12
