"""Resource limits: a quadrature rule too large for the machine is refused before allocation
(ResourceError, one line and exit 2 on the command line); rules of normal size are not."""

import time

import numpy as np
import pytest

from lyapopt import Box, GaussLegendre, MidpointGrid, MonteCarlo, Sobol, admissibility
from lyapopt.candidates import get_family
from lyapopt.errors import InputError, ResourceError
from lyapopt.optimize import SearchOptions, optimize_V
from lyapopt.problem import Problem
from lyapopt.quadrature import check_memory, memory_estimate, parse_rule
from lyapopt.resources import memory_limit
from lyapopt.systems import UNICYCLE
from lyapopt_cli import main


@pytest.mark.parametrize(
    "rule,points",
    [("gauss:100000", "1e+15 quadrature points on 3 axes"), ("mc:100000000000", "1e+11 quadrature points")],
)
def test_a_rule_beyond_the_machine_is_one_line_and_exit_2_quickly(capsys, rule, points):
    t0 = time.perf_counter()
    code = main(["score", "--family", "diag", "--rule", rule])
    seconds = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"lyapopt: error: rule {rule}: {points}"), err
    assert "GiB; the limit is" in err and "a quarter of" in err
    assert seconds < 10


@pytest.mark.parametrize(
    "rule,n",
    [
        ("gauss:64", 3),
        ("gauss:256", 3),
        ("grid:101", 3),
        ("gauss:64", 4),
        ("mc:262144", 3),
        ("sobol:1048576", 3),
        ("mc:4194304", 4),
    ],
)
def test_rules_of_normal_size_are_not_refused(rule, n):
    rule = parse_rule(rule)
    check_memory(rule, n, candidates=rule.chunk(Box.cube(1.0, n)))  # as admissibility_batch


def test_the_estimate_grows_with_the_rule_and_the_limit_is_a_quarter_of_memory(monkeypatch):
    monkeypatch.delenv("LYAPOPT_MEMORY_LIMIT_GIB", raising=False)
    limit, why = memory_limit()
    assert "a quarter of" in why and 0 < limit
    sizes = [memory_estimate(GaussLegendre(n), 3) for n in (64, 512, 4096)]
    assert sizes == sorted(sizes) and sizes[-1] > 64 * sizes[0]
    mc = [memory_estimate(MonteCarlo(n), 3) for n in (2**16, 2**24, 2**30)]
    assert mc == sorted(mc)
    assert memory_estimate(MidpointGrid(64), 3) < memory_estimate(GaussLegendre(64), 3)
    assert memory_estimate(Sobol(2**20), 3) == memory_estimate(MonteCarlo(2**20), 3)


def test_library_callers_get_the_check_too(monkeypatch):
    monkeypatch.setenv("LYAPOPT_MEMORY_LIMIT_GIB", "0.01")
    with pytest.raises(
        ResourceError, match=r"rule gauss:256: 1.68e\+07 quadrature points .* limit is 0.01 GiB"
    ):
        admissibility(lambda x: x @ x, UNICYCLE, Box.cube(), rule=GaussLegendre(256))
    with pytest.raises(ResourceError, match="rule mc:16777216"):
        MonteCarlo(2**24).points(Box.cube())
    # the optimiser's training rule is differentiated: every point of every start counts
    with pytest.raises(ResourceError, match=r"rule gauss:32: .* x 16 candidates"):
        optimize_V(get_family("diag"), Problem(), SearchOptions(train_rule=GaussLegendre(32)), progress=False)
    assert np.isclose(
        float(admissibility(lambda x: x @ x, UNICYCLE, Box.cube(), rule=GaussLegendre(8)).value), 1 / 3
    )


def test_a_bad_limit_is_an_input_error(monkeypatch):
    monkeypatch.setenv("LYAPOPT_MEMORY_LIMIT_GIB", "lots")
    with pytest.raises(InputError, match="LYAPOPT_MEMORY_LIMIT_GIB must be a finite number > 0"):
        memory_limit()


def test_a_cartesian_product_beyond_the_machine_is_refused(capsys):
    values = ",".join(str(1 + i) for i in range(10000))
    code = main(["score", "--param", f"c1={values}", "--param", f"c2={values}", "--param", f"c3={values}"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("lyapopt: error: --param: 1e+12 candidates (the Cartesian product of the values)")
