"""Shared small envs and jitted functions: JAX compile time dominates the suite, so tests reuse them."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

# The suite's programs are compiled with few of LLVM's optimisations (XLA's backend level 1), and run their
# matmuls on one thread (Eigen's), set before jax makes its CPU client, so that the xdist workers,
# subprocesses and notebook kernels inherit them. XLA compiling small programs over and over is most of
# the suite's CPU time, and a low level compiles them faster; the workers already
# keep every core busy, so a process's own threads only wait on each other. What a program computes does
# not change, only its float rounding, as on another CPU (no FMA contraction, other vector widths, other
# blocking): the suite holds either way. The tests that compare with a record made with the defaults run
# with them (`production_environ`); JAXPURSUIT_SUITE_XLA=default runs the whole suite with them.
# Level 1, not 0: at level 0 a run of two seeds side by side in one program (SAC vmapped over a seed axis)
# went non-finite on a 2-core AMD EPYC, where level 1 and the defaults keep it finite.
SUITE_XLA_FLAGS = ("--xla_backend_optimization_level=1", "--xla_cpu_multi_thread_eigen=false")
if os.environ.get("JAXPURSUIT_SUITE_XLA") != "default":
    _flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = " ".join([_flags, *(f for f in SUITE_XLA_FLAGS if f.split("=")[0] not in _flags)]).strip()

import jax  # noqa: E402  (after XLA_FLAGS)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

from jaxpursuit.env import PursuitEnv  # noqa: E402


def production_environ() -> dict[str, str]:
    """This process's environment without the suite's XLA flags: for a subprocess that must compute as a
    user's run does (bit for bit on this CPU), not as the suite's faster-compiled programs."""
    environ = dict(os.environ)
    flags = " ".join(f for f in environ.get("XLA_FLAGS", "").split() if f not in SUITE_XLA_FLAGS)
    if flags:
        environ["XLA_FLAGS"] = flags
    else:
        environ.pop("XLA_FLAGS", None)
    return environ


def run_at_defaults(script: str, *args: str, timeout: float) -> Any:
    """Run `python -c script args...` in a process of its own at XLA's default flags
    (`production_environ`) and return the JSON of its last line of output."""
    out = subprocess.run([sys.executable, "-c", script, *args], env=production_environ(), capture_output=True,
                         text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.hookimpl(trylast=True)  # after pytest's tmp_path plugin has set up its factory
def pytest_configure(config):
    """One XLA compilation cache per test session, in the session's temporary root (shared by the xdist
    workers and, through the environment, by the notebook kernels and subprocesses; pytest removes old
    roots): many tests compile the very same program in separate functions (a run and its resume, a
    run and the evaluate CLI on it). Compilation counts are of traces, so they do not change, and
    each session starts cold, so CI times a cold suite."""
    base = config._tmp_path_factory.getbasetemp()
    cache = (base.parent if hasattr(config, "workerinput") else base) / "xla-cache"
    cache.mkdir(exist_ok=True)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.3)
    if not hasattr(config, "workerinput"):
        config.stash[CHECKOUT] = checkout_state()


ROOT = Path(__file__).resolve().parents[1]
CHECKOUT = pytest.StashKey[str | None]()


def checkout_state() -> str | None:
    """The checkout's changed and untracked files, as git reports them (None outside a git checkout)."""
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                             capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


def pytest_sessionfinish(session, exitstatus):
    """The suite leaves the checkout as it found it: a test (or a command it runs) that writes into the
    repository, outside the files git ignores, fails the session, naming what changed."""
    config = session.config
    if hasattr(config, "workerinput") or CHECKOUT not in config.stash or config.stash[CHECKOUT] is None:
        return
    before, after = set(config.stash[CHECKOUT].splitlines()), set((checkout_state() or "").splitlines())
    if before != after:
        changed = sorted(after - before) + [f"(gone) {line}" for line in sorted(before - after)]
        print("\nthe suite changed the checkout:\n  " + "\n  ".join(changed))
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_xdist_auto_num_workers(config):
    """`-n auto`: one worker more than cores (at most 4, --maxprocesses): much of the suite waits on
    single-threaded compilation and on subprocesses, so on 2 cores a third worker finishes sooner
    (the whole suite 502 s against 536 s with two)."""
    return (os.cpu_count() or 1) + 1


# Seconds each slow test file took in a whole-suite run on 2 cores (pytest --durations=0, summed per file).
# xdist hands out whole files (--dist loadfile) in collection order (--no-loadscope-reorder), one to each
# worker and then a next one each, so the slowest start first and the short ones fill in around them,
# instead of one slow file running alone at the end. test_train.py goes first: its first run compiles the
# TINY_SHAPE programs, which the other files of that shape (queued behind files with programs of their
# own) then load from the compilation cache instead of compiling them alongside it. Only the order
# depends on these figures: a stale one costs time, never a result.
FIRST = ("test_train.py", "test_wrappers_gymnax.py", "test_pursuit.py")
FILE_SECONDS = {"test_train.py": 265, "test_curriculum.py": 205, "test_pursuit.py": 200,
                "test_train_resilience.py": 195, "test_wrappers_gymnax.py": 170, "test_experiment.py": 125,
                "test_parallel.py": 115, "test_crossq.py": 105, "test_wrappers.py": 100, "test_config_fuzz.py": 90,
                "test_league.py": 85, "test_train_learns.py": 75, "test_notebooks.py": 75, "test_sac.py": 60,
                "test_config.py": 60, "test_wrappers_jaxmarl.py": 55, "test_controllers.py": 50,
                "test_networks.py": 50, "test_observation.py": 50, "test_report_figures.py": 45,
                "test_export.py": 45, "test_fused.py": 45, "test_metrics.py": 40, "test_opponents.py": 40,
                "test_bench.py": 40, "test_exploit.py": 40, "test_policy.py": 30, "test_packaging.py": 30,
                "test_checkpoint.py": 30, "test_shield.py": 150,
                "test_migration.py": 25}


def pytest_collection_modifyitems(config, items):
    """FIRST, then the slowest files first (a stable sort: tests keep their order within a file)."""
    items.sort(key=lambda item: (item.path.name not in FIRST, -FILE_SECONDS.get(item.path.name, 0)))


# The suite replays the same examples on every run, so a green CI stays green on the same code; a
# search for new counterexamples is `pytest --hypothesis-profile=explore`.
settings.register_profile("suite", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("suite")

K_SMALL = 4
# The one tiny training shape of the suite's runs (each test adds what it needs: stages, budgets, names):
# runs of the same static config build the same programs, so the session's compilation cache compiles
# them once for every test, worker, subprocess and notebook kernel (Table 1 needs up to 17 obstacles).
TINY_SHAPE = ["env.max_obstacles=17", "env.max_steps=20", "train.num_envs=4", "train.iters_per_chunk=8",
              "train.learning_starts=16", "train.buffer_size=256", "sac.batch_size=16", "sac.hidden=[16,16]",
              "eval.episodes=4"]


def import_without(monkeypatch, module: str, package: str):
    """Import `module` afresh as if `package` were not installed (every module of it blocked); returns
    what the import raised. monkeypatch puts everything back after the test."""
    import importlib
    import sys

    monkeypatch.delitem(sys.modules, module, raising=False)
    for name in [m for m in sys.modules if m.split(".")[0] == package]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError) as raised:
        importlib.import_module(module)
    return raised.value


@functools.cache
def pool_env(env: PursuitEnv, agent, max_snapshots: int = 1) -> PursuitEnv:
    """`env` with the league's pool as its policy opponent, as `loop.make_train` needs."""
    from jaxpursuit.loop import league

    template = jax.eval_shape(agent.init, jax.random.key(0)).actor_params
    return league.pool_env(env, agent.deterministic_action, template, max_snapshots)


def small_env(max_obstacles: int = K_SMALL, n_rays: int = 1, max_steps: int = 50, obs_mode: str = "egocentric"):
    return PursuitEnv(max_obstacles=max_obstacles, n_rays=n_rays, max_steps=max_steps, obs_mode=obs_mode)


@functools.cache
def jitted(env: PursuitEnv):
    """(reset, step_env, step, batched reset, batched step) of `env`, jitted once per env."""
    reset = jax.jit(env.reset)
    step_env = jax.jit(env.step_env)
    step = jax.jit(env.step)
    vreset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    vstep = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    return reset, step_env, step, vreset, vstep


@pytest.fixture
def fresh_programs():
    """The test's first run builds and compiles its own programs: none kept from an earlier test of this
    process (`setup.forget_programs`), so that its compile counts are its own."""
    from jaxpursuit.experiment.setup import forget_programs

    forget_programs()


@pytest.fixture
def env():
    return small_env()


@pytest.fixture
def params(env):
    return env.make_params(n_obstacles_min=2, n_obstacles_max=K_SMALL, b_mix=(0.3, 0.3, 0.4, 0.0))


def tree_allclose(a, b, atol=1e-6) -> bool:
    leaves_a, leaves_b = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(leaves_a) == len(leaves_b) and all(
        bool(jnp.allclose(x, y, atol=atol, equal_nan=True)) for x, y in zip(leaves_a, leaves_b, strict=True)
    )


def checkpoint_leaves(cfg, run_dir) -> tuple[dict, list[np.ndarray]]:
    """A run's latest checkpoint: its meta, and the runner's and opponent's leaves as NumPy arrays (PRNG
    keys as their data), for bit-for-bit comparisons of runs."""
    from jaxpursuit.experiment.setup import Setup
    from jaxpursuit.runs import loading
    from jaxpursuit.runs.checkpoint import Checkpointer

    ckpt = Checkpointer(run_dir / "checkpoints")
    restored = loading.restore(Setup.create(cfg), ckpt, None)
    ckpt.close()
    leaves = [jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x
              for x in jax.tree.leaves((restored.runner, restored.opponent))]
    return restored.meta, [np.asarray(x) for x in leaves]


@contextlib.contextmanager
def backend_compilations():
    """The names of the programs XLA compiled inside the block, one entry per compilation (empty:
    nothing compiled), from jax.monitoring's backend-compile events (e.g. "jit(train_chunk)")."""
    compiles = []

    def listener(event, *args, **kwargs):
        if "backend_compile" in event:
            compiles.append(str(kwargs.get("fun_name", event)))

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield compiles
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
