"""dualarm.configure(): importing dualarm changes nothing; configure() applies float64 and the
reproducible instruction set once; a fresh compile never switches JAX's cache off elsewhere."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import jax
import numpy as np
import pytest

from dualarm import executables
from dualarm.config import REPRODUCIBLE_ISA_FLAG

IMPORTS_THEN_CONFIGURE = f"""
import os, warnings
import jax, matplotlib
import dualarm, dualarm.simulation, dualarm.sweep.chunks, dualarm.viz.field, dualarm.viz.animate
import dualarm.robot.chains, dualarm.robot.animate, dualarm.viz.plot, dualarm.viz.plot_grasp3d
assert "XLA_FLAGS" not in os.environ, os.environ["XLA_FLAGS"]
assert not jax.config.jax_enable_x64
assert matplotlib.rcParams._get_backend_or_none() is None  # no backend forced by an import
with warnings.catch_warnings():
    warnings.simplefilter("error")
    dualarm.configure()
    dualarm.configure()  # idempotent
assert os.environ["XLA_FLAGS"].split() == [{REPRODUCIBLE_ISA_FLAG!r}]
assert jax.config.jax_enable_x64 and dualarm.config.reproducible_isa()
assert jax.numpy.ones(2).dtype == "float64"
"""

TOO_LATE = """
import warnings
import jax.numpy as jnp
import dualarm
float(jnp.ones(1)[0])  # JAX's CPU backend starts here, without the cap
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    dualarm.configure()
assert any("before any JAX computation" in str(w.message) for w in caught), caught
assert not dualarm.config.reproducible_isa()  # says so: the flag was not added
assert jnp.ones(1).dtype == "float64"
"""

FIRST_COMPILE_FRESH = """
import sys
import jax, jax.numpy as jnp, numpy as np
import jax.monitoring
from dualarm import executables
from dualarm.config import configure
configure(compilation_cache=sys.argv[1])
used = []
jax.monitoring.register_event_listener(
    lambda name, **kw: used.append(name) if name.endswith("compile_requests_use_cache") else None
)
executables.call("first", jax.jit(lambda x: x + 1.0), (), np.ones(3))  # the process's 1st compile
used.clear()
jax.jit(lambda x: jnp.sin(x))(np.ones(3)).block_until_ready()
assert used, "the persistent cache stayed off after a fresh compile"
"""


def _python(code: str, *args: str) -> None:
    unset = ("XLA_FLAGS", "DUALARM_NATIVE_ISA", "MPLBACKEND")  # as a fresh process has them
    env = {k: v for k, v in os.environ.items() if k not in unset}
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr[-3000:]


def _python_json(code: str, *args: str) -> dict:
    import json

    unset = ("XLA_FLAGS", "DUALARM_NATIVE_ISA", "MPLBACKEND")
    env = {k: v for k, v in os.environ.items() if k not in unset}
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_changes_nothing_and_configure_applies_once():
    _python(IMPORTS_THEN_CONFIGURE)


def test_configure_after_jax_started_warns_and_says_the_isa_is_not_capped():
    _python(TOO_LATE)


def test_a_first_compile_without_the_cache_does_not_switch_it_off(tmp_path):
    _python(FIRST_COMPILE_FRESH, str(tmp_path))


def test_a_fresh_compile_leaves_the_cache_on_for_other_threads():
    seen: dict[str, bool] = {}

    class Probe:  # stands in for a jitted function: records the flag while "compiling"
        def lower(self, *args):
            return self

        def compile(self, compiler_options=None):
            seen["compiling thread"] = jax.config.jax_enable_compilation_cache
            other = threading.Thread(
                target=lambda: seen.update(other=jax.config.jax_enable_compilation_cache)
            )
            other.start()
            other.join()
            return "executable"

    assert jax.config.jax_enable_compilation_cache
    assert executables._compile_fresh(Probe(), (np.ones(2),)) == "executable"
    assert seen == {"compiling thread": False, "other": True}
    assert jax.config.jax_enable_compilation_cache


FLOAT64_WHATEVER_CAME_FIRST = """
import json, sys, warnings
parts = sys.argv[1].split(",")
warnings.simplefilter("always")
out = {}
with warnings.catch_warnings(record=True) as caught:
    import jax, jax.numpy as jnp, numpy as np
    assert jnp.ones(3).dtype == "float32"  # the caller computes first, in JAX's float32
    from dualarm.robot.models import panda_arm
    arm = panda_arm("right")
    q = np.array([0.1, -0.3, 0.2, -1.5, 0.1, 1.2, 0.3])
    out["T"] = arm.fk(q)
    out["J"] = arm.jacobian(jnp.asarray(q, jnp.float32))
    jax.config.update("jax_enable_x64", False)  # and turns x64 off again
    import dualarm
    sc = dualarm.load_scenario("fig4", {"solver.t_max": 0.05})
    out["x"] = dualarm.simulate(sc).data["x"].values[-1]
    if "batch" in parts:
        from dualarm.end_effectors.batch import run_batch
        jax.config.update("jax_enable_x64", False)
        out["batch"] = np.array(run_batch([sc], evaluation="elementwise")[0]["final"])
    if "loop" in parts:
        from dualarm.robot.physics_loop import LoopProblem
        from dualarm.robot.loop_settings import LoopSettings
        jax.config.update("jax_enable_x64", False)
        grasp = dualarm.load_scenario("grasp")
        out["q0"] = LoopProblem("mujoco", grasp, "hybrid", LoopSettings()).start_configuration()
ours = [str(w.message) for w in caught if "dualarm" in str(w.message) + str(w.filename)]
assert not ours, ours
assert {k: str(np.asarray(v).dtype) for k, v in out.items()} == dict.fromkeys(out, "float64")
print(json.dumps({k: np.asarray(v).tolist() for k, v in out.items()}))
"""


def _same_as_this_process(got: dict) -> None:
    """The subprocess's numbers against this (configured) process's."""
    from dualarm.robot.models import panda_arm
    from dualarm.scenario_kind import load_scenario
    from dualarm.simulation import simulate

    arm = panda_arm("right")
    q = np.array([0.1, -0.3, 0.2, -1.5, 0.1, 1.2, 0.3])
    np.testing.assert_allclose(got["T"], arm.fk(q), rtol=0, atol=1e-15)
    q32 = np.asarray(q, np.float32).astype(float)  # the subprocess's q was float32
    np.testing.assert_allclose(got["J"], arm.jacobian(q32), rtol=0, atol=1e-15)
    sc = load_scenario("fig4", {"solver.t_max": 0.05})
    if "batch" in got:
        from dualarm.end_effectors.batch import run_batch

        final = run_batch([sc], evaluation="elementwise")[0]["final"]
        np.testing.assert_allclose(got["batch"], final, rtol=0, atol=1e-12)
        # without the instruction-set cap (JAX started first) rounding may differ in the last bit
        x = simulate(sc).data["x"].values[-1]
        np.testing.assert_allclose(got["x"], x, rtol=0, atol=1e-12)
    if "q0" in got:
        from dualarm.robot.loop_settings import LoopSettings
        from dualarm.robot.physics_loop import LoopProblem

        prob = LoopProblem("mujoco", load_scenario("grasp"), "hybrid", LoopSettings())
        np.testing.assert_allclose(got["q0"], prob.start_configuration(), rtol=0, atol=1e-12)


def test_kinematics_and_simulate_compute_in_float64_whatever_the_caller_did_first():
    """Called after the caller computed in float32 and turned x64 off: float64, no dualarm
    warning, and the numbers of a configured process."""
    _same_as_this_process(_python_json(FLOAT64_WHATEVER_CAME_FIRST, "kinematics,simulate"))


@pytest.mark.slow
def test_batched_runs_and_the_closed_loop_compute_in_float64_whatever_the_caller_did_first():
    _same_as_this_process(_python_json(FLOAT64_WHATEVER_CAME_FIRST, "batch,loop"))
