"""Which settings change a run's numbers: the same small run under several XLA/JAX settings.

    python -m bench.determinism            # prints JSON and a markdown table, rewrites bench/README.md's section
    python -m bench.determinism --no-readme

Each case trains the same small config (stage I, 8 envs, 64 x 64 networks, 500 iterations) in a
fresh subprocess with one setting changed, and fingerprints the result: a SHA-256 of the final
actor's parameters and the last metrics line's critic loss. A case equal to the default's
fingerprint reproduces it bit for bit.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile

from bench import report

RUN = ["env.max_obstacles=2", "env.max_steps=20", "curriculum.stages.I.n_obstacles=[1,2]", "train.num_envs=8",
       "train.iters_per_chunk=50", "train.total_env_steps=4000", "train.learning_starts=200",
       "train.buffer_size=4000", "train.checkpoint_every=100", "sac.batch_size=64", "sac.hidden=[64,64]",
       "eval.episodes=8"]

PROBE = """
import hashlib, json, sys
import jax, numpy as np
from jaxpursuit import config
from jaxpursuit.jobs import host_loop
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.runs import loading
from jaxpursuit.runs.checkpoint import Checkpointer
cfg = config.load(sys.argv[1:])
host_loop.run(cfg, progress=False)
ckpt = Checkpointer(f"{cfg.run.dir}/{cfg.run.name}/checkpoints")
runner = loading.restore(Setup.create(cfg), ckpt, None).runner
ckpt.close()
digest = hashlib.sha256(b"".join(np.asarray(x).tobytes() for x in jax.tree.leaves(runner.agent.actor_params)))
last = [json.loads(line) for line in open(f"{cfg.run.dir}/{cfg.run.name}/metrics.jsonl")][-1]
print("RESULT " + json.dumps({"actor_sha256": digest.hexdigest()[:16], "critic_loss": last["critic_loss"]}))
"""

# name: (environment variables, command prefix, what it changes)
CACHE = "{root}/xla-cache"  # the first two cases share a persistent compilation cache: the second loads from it
CASES = {
    "default": ({"JAX_COMPILATION_CACHE_DIR": CACHE}, [], "compiled, into a fresh cache"),
    "default, again": ({"JAX_COMPILATION_CACHE_DIR": CACHE}, [], "another process, programs from the cache"),
    "no compilation cache": ({"JAX_COMPILATION_CACHE_DIR": None}, [], "compiled afresh"),
    "one core (taskset -c 0)": ({}, ["taskset", "-c", "0"], "XLA sees 1 core"),
    "Eigen single-threaded": ({"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"},
                              [], "XLA_FLAGS"),
    "fast math": ({"XLA_FLAGS": "--xla_cpu_enable_fast_math=true"}, [], "XLA_FLAGS"),
    "backend optimisation level 0 (the test suite's)": ({"XLA_FLAGS": "--xla_backend_optimization_level=0"}, [],
                                                        "XLA_FLAGS"),
    "2 host devices (1 used)": ({"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}, [], "XLA_FLAGS"),
    "matmul precision highest": ({"JAX_DEFAULT_MATMUL_PRECISION": "highest"}, [], "jax config"),
    "threefry partitionable off": ({"JAX_THREEFRY_PARTITIONABLE": "false"}, [], "jax config: the random bits"),
}


def run_case(root: str, name: str, env: dict, prefix: list[str]) -> dict:
    environ = dict(os.environ)
    for k, v in env.items():
        if v is None:
            environ.pop(k, None)
        else:
            environ[k] = v.format(root=root)
    tag = "".join(c if c.isalnum() else "-" for c in name)
    out = subprocess.run([*prefix, sys.executable, "-c", PROBE, *RUN, f"run.dir={root}", f"run.name={tag}"],
                         capture_output=True, text=True, env=environ)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if out.returncode or not lines:
        return {"error": (out.stderr.strip().splitlines() or ["no output"])[-1][:200]}
    return json.loads(lines[0][len("RESULT "):])


def markdown(result: dict) -> str:
    m = result["machine"]
    rows = ["| setting | how | actor SHA-256 (16) | last critic loss | same as default |", "|---|---|---|---:|:-:|"]
    for name, r in result["cases"].items():
        if "error" in r:
            rows.append(f"| {name} | {r['how']} | failed: {r['error']} | | |")
        else:
            rows.append(f"| {name} | {r['how']} | `{r['actor_sha256']}` | {r['critic_loss']:.9g} | "
                        f"{'yes' if r['same'] else '**no**'} |")
    return (f"Measured {result['date']} with `python -m bench.determinism` on {m['cpu_count']} CPU cores "
            f"({m['backend']}, jax {m['jax']}): the same small stage I run (8 envs, 64 × 64 networks, 500 "
            "iterations) in a fresh process per setting.\n\n" + "\n".join(rows))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    cases = {}
    with tempfile.TemporaryDirectory(prefix="jaxpursuit-determinism-") as root:
        for name, (env, prefix, how) in CASES.items():
            cases[name] = {**run_case(root, name, env, prefix), "how": how}
            print(name, cases[name], file=sys.stderr, flush=True)
    base = cases["default"]
    for r in cases.values():
        r["same"] = "error" not in r and r["actor_sha256"] == base["actor_sha256"] \
            and r["critic_loss"] == base["critic_loss"]
    result = {"date": datetime.date.today().isoformat(), "machine": report.machine(), "cases": cases}
    if args.update_readme:
        report.write_section("determinism", markdown(result))
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
