"""Env-steps/s of the full PursuitEnv step, JAX against the plain NumPy reference, side by side.

    python -m bench.env_throughput            # the full grid; prints JSON, rewrites bench/README.md's table
    python -m bench.env_throughput --quick    # a small grid, README untouched
    python -m bench.env_throughput --against HEAD~1 --sizes 4096:16:1,1:16:1 --out r.json
                                              # the working tree's env against REV's, alternating

The JAX side is one jitted `lax.scan` over `vmap(env.step)` (auto-reset included) whose actions and
per-env keys are drawn inside the scan from a counter hash, as a policy's would be; the NumPy side is
`bench.numpy_reference.NumpyEnv.step` with actions from NumPy's generator. Both run the default
scripted car B (straight and circle, with avoidance) and obstacles sized by the defaults, with the
obstacle count fixed at the grid's value. Each figure is the median of `--repeats` timed runs after a
warm-up; compile_s is the XLA compile time of the scan.

`--against REV` times only JAX: the working tree's `PursuitEnv` and REV's (its whole `jaxpursuit/env/`
package, loaded beside the working tree's), compiled side by side and timed in alternating runs, so that
a load that comes and goes on a shared machine falls on both alike.
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from bench import report
from bench.numpy_reference import NumpyEnv
from jaxpursuit.env import PursuitEnv, hashrng

ROOT = Path(__file__).resolve().parents[1]
GRID_ENVS = (1, 256, 4096, 16384)
GRID_OBSTACLES = (0, 16)
GRID_RAYS = (1, 16)
# --scene: obstacle sizes and start square of the default env, or of Table 1's stage VI (obstacles of 6-20 m)
SCENES = {"default": {}, "VI": {"obstacle_size_min": 6.0, "obstacle_size_max": 20.0, "start_size": 80.0}}


def jax_rollout(num_envs: int, n_obstacles: int, n_rays: int, n_steps: int, env_cls: type = PursuitEnv,
                scene: str = "default"):
    """A compiled function (state, key) -> (state, key, reward sum) running n_steps of all envs."""
    env = env_cls(max_obstacles=n_obstacles, n_rays=n_rays)
    params = env.make_params(n_obstacles_min=n_obstacles, n_obstacles_max=n_obstacles, **SCENES[scene])
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def body(carry, _):
        state, key, total = carry
        key, k_env, k_act = hashrng.split(key, 3)
        actions = 2.0 * hashrng.uniforms(k_act, num_envs * 2).reshape(num_envs, 2) - 1.0
        _, state, reward, _, _ = vstep(hashrng.split(k_env, num_envs), state, actions, params)
        return (state, key, total + jnp.sum(reward)), None

    @jax.jit
    def rollout(state, key):
        (state, key, total), _ = jax.lax.scan(body, (state, key, jnp.float32(0)), None, length=n_steps)
        return state, key, total

    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(0), num_envs), params)
    key = jax.random.key(1)
    t0 = time.perf_counter()
    compiled = rollout.lower(state, key).compile()
    return compiled, state, key, time.perf_counter() - t0


def time_jax(num_envs: int, n_obstacles: int, n_rays: int, repeats: int, work: float) -> tuple[float, float]:
    """(median env-steps/s, compile seconds)."""
    rates, compile_s = jax_rates(num_envs, n_obstacles, n_rays, repeats, work)
    return statistics.median(rates), compile_s


def n_jax_steps(num_envs: int, work: float) -> int:
    return int(max(50, min(4000, work / num_envs)))


def jax_rates(num_envs: int, n_obstacles: int, n_rays: int, repeats: int, work: float) -> tuple[list[float], float]:
    """(env-steps/s of each of `repeats` timed runs after a warm-up, compile seconds)."""
    n_steps = n_jax_steps(num_envs, work)
    compiled, state, key, compile_s = jax_rollout(num_envs, n_obstacles, n_rays, n_steps)
    state, key, total = compiled(state, key)
    jax.block_until_ready(total)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, key, total = compiled(state, key)
        jax.block_until_ready(total)
        rates.append(num_envs * n_steps / (time.perf_counter() - t0))
    assert np.isfinite(float(total)), "non-finite reward in the benchmark rollout"
    return rates, compile_s


def time_numpy(num_envs: int, n_obstacles: int, n_rays: int, repeats: int, work: float) -> float:
    overrides = dict(n_obstacles_min=n_obstacles, n_obstacles_max=n_obstacles)
    ref = NumpyEnv(max_obstacles=n_obstacles, n_rays=n_rays, params=overrides)
    rng = np.random.default_rng(0)
    state = ref.reset(rng, num_envs)
    n_steps = int(max(20, min(2000, work / num_envs)))
    rates = []
    for r in range(repeats + 1):
        t0 = time.perf_counter()
        for _ in range(n_steps):
            actions = rng.uniform(-1.0, 1.0, (num_envs, 2)).astype(np.float32)
            _, state, _, _, _ = ref.step(rng, state, actions)
        if r:  # the first run warms caches
            rates.append(num_envs * n_steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def env_class_at(rev: str) -> type:
    """`PursuitEnv` as jaxpursuit/env/ defines it at git revision `rev`: the whole env package of that
    revision (it imports nothing outside itself), loaded under another name beside the working tree's."""
    name = "env_at_" + git_rev(rev)[:12]
    if name not in sys.modules:
        listing = subprocess.run(["git", "ls-tree", "--name-only", rev, "jaxpursuit/env/"], cwd=ROOT, check=True,
                                 capture_output=True, text=True).stdout.split()
        root = Path(tempfile.mkdtemp()) / name
        root.mkdir()
        for path in listing:
            if path.endswith(".py"):
                source = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True, capture_output=True,
                                        text=True).stdout
                (root / Path(path).name).write_text(source.replace("jaxpursuit.env", name))
        sys.path.insert(0, str(root.parent))
        importlib.import_module(name)
    return importlib.import_module(f"{name}.pursuit").PursuitEnv


def git_rev(rev: str) -> str:
    out = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, check=True, capture_output=True, text=True)
    return out.stdout.strip()


def changed() -> list[str]:
    """The files under jaxpursuit/ where the working tree differs from HEAD."""
    out = subprocess.run(["git", "diff", "--name-only", "HEAD", "--", "jaxpursuit"], cwd=ROOT, check=True,
                         capture_output=True, text=True)
    return out.stdout.split()


def compare(rev: str, sizes: list[tuple[int, int, int]], repeats: int, work: float,
            scene: str = "default") -> list[dict]:
    """Env-steps/s of the working tree's env ("new") and REV's ("old") at each (envs, obstacles, rays),
    `repeats` timed runs of each, alternating new, old, ..., new, old, ... after a warm-up of both."""
    variants = {"new": PursuitEnv, "old": env_class_at(rev)}
    rows = []
    for n, k, r in sizes:
        n_steps = n_jax_steps(n, work)
        runs = {name: list(jax_rollout(n, k, r, n_steps, cls, scene)) for name, cls in variants.items()}
        rates = {name: [] for name in variants}
        for i in range(repeats + 1):
            for name, run in runs.items():
                compiled, state, key, _ = run
                t0 = time.perf_counter()
                state, key, total = compiled(state, key)
                jax.block_until_ready(total)
                if i:  # the first round warms up
                    rates[name].append(n * n_steps / (time.perf_counter() - t0))
                run[1], run[2] = state, key
        med = {name: statistics.median(v) for name, v in rates.items()}
        rows.append({"num_envs": n, "n_obstacles": k, "n_rays": r, "steps_per_run": n_steps,
                     **{f"{name}_steps_per_s": report.spread(v) for name, v in rates.items()},
                     **{f"{name}_compile_s": runs[name][3] for name in variants},
                     **{f"{name}_over_old": med[name] / med["old"] for name in variants if name != "old"}})
        print(json.dumps(rows[-1]), file=sys.stderr)
    return rows


def markdown_table(result: dict) -> str:
    rows = ["| envs | obstacles | rays | JAX steps/s | NumPy steps/s | JAX / NumPy | JAX ns per env-step | compile s |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["results"]:
        rows.append(f"| {r['num_envs']} | {r['n_obstacles']} | {r['n_rays']} | {r['jax_steps_per_s']:.3g} | "
                    f"{r['numpy_steps_per_s']:.3g} | {r['speedup']:.1f} | {1e9 / r['jax_steps_per_s']:.0f} | "
                    f"{r['compile_s']:.1f} |")
    m = result["machine"]
    head = (f"Measured {result['date']} with `python -m bench.env_throughput` on {m['cpu_count']} CPU cores "
            f"({m['backend']}, jax {m['jax']}, numpy {m['numpy']}); medians of {result['repeats']} runs.")
    return "\n".join([head, "", *rows])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a small grid (envs 1, 256; 16 obstacles; 1 ray), no README")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=float, default=2e6, help="env-steps per timed JAX run (NumPy: a quarter)")
    report.add_update_flag(ap)
    ap.add_argument("--against", metavar="REV", help="time the working tree's env against REV's (JAX only)")
    ap.add_argument("--sizes", default="4096:16:1,1:16:1", help="with --against: envs:obstacles:rays, comma separated")
    ap.add_argument("--scene", default="default", choices=list(SCENES), help="with --against: the obstacles' sizes")
    ap.add_argument("--out", type=Path, help="also write the JSON result to this file")
    args = ap.parse_args(argv)
    if args.against:
        sizes = [tuple(int(v) for v in s.split(":")) for s in args.sizes.split(",")]
        result = {"benchmark": "env_throughput_against", "date": time.strftime("%Y-%m-%d"),
                  "command": "python -m bench.env_throughput " + " ".join(sys.argv[1:] if argv is None else argv),
                  "against": git_rev(args.against), "working_tree": git_rev("HEAD"), "uncommitted": changed(),
                  "repeats": args.repeats, "work": args.work, "scene": args.scene, "machine": report.machine(),
                  "results": compare(args.against, sizes, args.repeats, args.work, args.scene)}
        print(json.dumps(result, indent=1))
        if args.out:
            args.out.write_text(json.dumps(result, indent=1) + "\n")
        return result
    grid = [(n, k, r) for n in GRID_ENVS for k in GRID_OBSTACLES for r in GRID_RAYS]
    if args.quick:
        grid = [(1, 16, 1), (256, 16, 1)]
    results = []
    for n, k, r in grid:
        jax_rate, compile_s = time_jax(n, k, r, args.repeats, args.work)
        np_rate = time_numpy(n, k, r, args.repeats, args.work / 4)
        results.append({"num_envs": n, "n_obstacles": k, "n_rays": r, "jax_steps_per_s": jax_rate,
                        "numpy_steps_per_s": np_rate, "speedup": jax_rate / np_rate, "compile_s": compile_s})
    result = {"benchmark": "env_throughput", "date": time.strftime("%Y-%m-%d"), "repeats": args.repeats,
              "machine": report.machine(), "results": results}
    print(json.dumps(result, indent=1))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    if args.update_readme and not args.quick:
        report.write_section("env_throughput", markdown_table(result))
    return result


if __name__ == "__main__":
    main()
