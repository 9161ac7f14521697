"""lyapopt.configure(): importing lyapopt has no global side effects; configure() turns float64
on and asks for one CPU device per core; float64 work without it fails with a clear message.

Each case runs in a fresh interpreter: JAX's configuration and device count are process-wide."""

import json
import os
import subprocess
import sys
import textwrap

import pytest


def fresh(code: str, **env: str) -> dict:
    """Run ``code`` in a new interpreter (CPU only, no lyapopt or XLA settings inherited) and
    return the JSON object it prints last."""
    own = ("LYAPOPT_CPU_DEVICES", "JAX_ENABLE_X64", "LYAPOPT_FAST_COMPILE", "LYAPOPT_ADDED_LOOP_EMITTERS")
    base = {k: v for k, v in os.environ.items() if k not in own}
    base.pop("XLA_FLAGS", None)
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env={**base, "JAX_PLATFORMS": "cpu", **env},
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_importing_lyapopt_controllers_and_the_law_changes_no_global_setting():
    out = fresh(
        """
        import json, os
        import jax
        before = (os.environ.get("XLA_FLAGS"), jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices)
        import lyapopt, lyapopt_cli, controllers, lyapopt_tb3.law, lyapopt_tb3.params
        after = (os.environ.get("XLA_FLAGS"), jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices)
        print(json.dumps({"before": before, "after": after}))
        """,
        XLA_FLAGS="--xla_cpu_enable_fast_math=false",
    )
    assert out["before"] == ["--xla_cpu_enable_fast_math=false", False, -1]
    assert out["after"] == out["before"]


def test_float64_work_without_configure_says_how_to_turn_it_on():
    out = fresh(
        """
        import json
        import jax.numpy as jnp
        import numpy as np
        import lyapopt
        from lyapopt import Box, GaussLegendre, admissibility, admissibility_batch
        from lyapopt.candidates import DIAG, get_family
        from lyapopt.errors import ConfigurationError
        from lyapopt.optimize import SearchOptions, measured_constraint, optimize_V
        from lyapopt.problem import Problem
        from lyapopt.systems import UNICYCLE

        messages = []
        calls = [
            lambda: admissibility(lambda x: x @ x, UNICYCLE, Box.cube(), rule=GaussLegendre(8)),
            lambda: admissibility_batch(DIAG.V, {k: np.ones(2) for k in ("c1", "c2", "c3")},
                                        UNICYCLE, Box.cube(), rule=GaussLegendre(8)),
            lambda: Problem().score(DIAG, {k: np.ones(1) for k in ("c1", "c2", "c3")}, progress=False),
            lambda: optimize_V(get_family("diag"), Problem(), SearchOptions(steps=10), progress=False),
            lambda: measured_constraint(DIAG, {"c1": 1.0, "c2": 1.0, "c3": 1.0}, Box.cube()),
        ]
        for call in calls:
            try:
                call()
            except ConfigurationError as exc:
                messages.append(str(exc))
        j32 = admissibility(lambda x: x @ x, UNICYCLE, Box.cube(), rule=GaussLegendre(8), dtype=jnp.float32)
        print(json.dumps({"messages": messages, "float32": float(j32.value)}))
        """
    )
    assert len(out["messages"]) == 5
    for message in out["messages"]:
        assert message.endswith(
            "needs float64: call lyapopt.configure() (or jax.config.update('jax_enable_x64', True)) "
            "before computing"
        )
    assert out["messages"][0].startswith("admissibility needs float64")
    assert out["messages"][3].startswith("optimize_V needs float64")
    assert abs(out["float32"] - 1 / 3) < 1e-5  # float32 needs no configuration


def test_configure_enables_float64_and_one_cpu_device_per_core():
    out = fresh(
        """
        import json
        import jax, jax.numpy as jnp
        import lyapopt
        from lyapopt.errors import ConfigurationError
        lyapopt.configure()
        lyapopt.configure()  # idempotent
        devices = jax.device_count()
        dtype = str(jnp.asarray(1.0).dtype)
        lyapopt.configure()  # after the backend is up: leaves the count as it is
        lyapopt.configure(cpu_devices=devices)  # the running count: fine
        try:
            lyapopt.configure(cpu_devices=devices + 1)
            refused = ""
        except ConfigurationError as exc:
            refused = str(exc)
        print(json.dumps({"devices": devices, "dtype": dtype, "refused": refused}))
        """
    )
    assert out["devices"] == min(os.cpu_count() or 1, 8)
    assert out["dtype"] == "float64"
    assert "already running with" in out["refused"] and "before the first JAX computation" in out["refused"]


LOOP = "--xla_cpu_use_fusion_emitters=false"


@pytest.mark.parametrize(
    "flags, version, choice, inherited, expected",
    [
        ("", "0.10.2", None, False, LOOP),
        ("--xla_cpu_enable_fast_math=false", "0.10.0", "1", False, f"--xla_cpu_enable_fast_math=false {LOOP}"),
        ("--xla_cpu_use_fusion_emitters=true", "0.10.2", None, False, "--xla_cpu_use_fusion_emitters=true"),  # the user's
        (LOOP, "0.10.2", "0", False, LOOP),  # the user's own, even with LYAPOPT_FAST_COMPILE=0
        ("", "0.10.2", "0", False, ""),  # LYAPOPT_FAST_COMPILE=0
        ("", "0.10.2", " Off ", False, ""),
        ("", "0.9.2", None, False, ""),  # a jaxlib not checked: XLA would end the process at an unknown flag
        ("", "0.11.0", None, False, ""),
        ("", "1.0.dev20270101", None, False, ""),
        ("", "garbage", None, False, ""),
        # lyapopt's flag inherited from the process that started this one: decided again
        (LOOP, "0.10.2", None, True, LOOP),
        (LOOP, "0.10.2", "0", True, ""),
        (f"--xla_cpu_enable_fast_math=false {LOOP}", "0.11.0", None, True, "--xla_cpu_enable_fast_math=false"),
    ],
)
def test_the_loop_emitters_are_asked_for_only_where_the_flag_is_known(flags, version, choice, inherited, expected):
    from lyapopt._config import loop_emitter_flags

    assert loop_emitter_flags(flags, version, choice, inherited) == expected


@pytest.mark.parametrize(
    "env,call,devices",
    [
        ({"LYAPOPT_CPU_DEVICES": "1"}, "lyapopt.configure()", 1),
        ({"LYAPOPT_CPU_DEVICES": "3"}, "lyapopt.configure()", 3),
        ({"LYAPOPT_CPU_DEVICES": "3"}, "lyapopt.configure(cpu_devices=2)", 2),  # the argument wins
        ({"XLA_FLAGS": "--xla_force_host_platform_device_count=3"}, "lyapopt.configure()", 3),
        ({"LYAPOPT_FAST_COMPILE": "0"}, "lyapopt.configure(cpu_devices=2)", 2),
    ],
)
def test_the_device_count_can_be_chosen(env, call, devices):
    out = fresh(
        f"""
        import json
        import jax
        import lyapopt
        {call}
        import os
        print(json.dumps({{"devices": jax.device_count(), "flags": os.environ.get("XLA_FLAGS", "")}}))
        """,
        **env,
    )
    assert out["devices"] == devices
    # and the CPU compiler's loop emitters, whatever the device count, where this jaxlib has them
    # and LYAPOPT_FAST_COMPILE is not off
    import jaxlib

    from lyapopt._config import loop_emitter_flags

    asked = loop_emitter_flags("", jaxlib.__version__, env.get("LYAPOPT_FAST_COMPILE")).split()
    flags = out["flags"].split()
    assert set(asked) <= set(flags) and (asked or LOOP not in flags), (asked, flags)


def test_a_bad_device_count_is_an_input_error():
    out = fresh(
        """
        import json
        import lyapopt
        from lyapopt.errors import InputError
        messages = []
        for call in (lambda: lyapopt.configure(), lambda: lyapopt.configure(cpu_devices=0)):
            try:
                call()
            except InputError as exc:
                messages.append(str(exc))
        print(json.dumps(messages))
        """,
        LYAPOPT_CPU_DEVICES="many",
    )
    assert out == [
        "LYAPOPT_CPU_DEVICES must be an integer >= 1, got 'many'",
        "configure(cpu_devices=...) must be an integer >= 1, got 0",
    ]


def test_a_log_dir_that_cannot_be_made_is_one_parameter_error_naming_it(tmp_path):
    from lyapopt_tb3.params import ParameterError, check_log_dir

    check_log_dir(str(tmp_path / "made" / "here"))
    assert (tmp_path / "made" / "here").is_dir()
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(ParameterError) as exc:
        check_log_dir(str(blocker / "logs"))
    assert str(exc.value).startswith(f"parameter 'log_dir': cannot create {str(blocker / 'logs')!r}: ")


def test_the_command_lines_compile_cache_folder_and_off(tmp_path, monkeypatch):
    """use_compile_cache: LYAPOPT_COMPILE_CACHE names the folder (made if missing), off turns it off,
    unset it is XDG_CACHE_HOME/lyapopt/jax; JAX's cache folder is set to it."""
    import jax

    from lyapopt._config import use_compile_cache

    before = jax.config.jax_compilation_cache_dir
    try:
        monkeypatch.setenv("LYAPOPT_COMPILE_CACHE", str(tmp_path / "c"))
        assert use_compile_cache() == str(tmp_path / "c") and (tmp_path / "c").is_dir()
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "c")
        monkeypatch.setenv("LYAPOPT_COMPILE_CACHE", "off")
        assert use_compile_cache() is None
        monkeypatch.delenv("LYAPOPT_COMPILE_CACHE")
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
        assert use_compile_cache() == str(tmp_path / "x" / "lyapopt" / "jax")
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
