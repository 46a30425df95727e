"""SAC throughput: the isolated update against the machine's matmul rate, and the fused training loop.

    python -m bench.sac_throughput            # prints JSON, rewrites bench/README.md's sac_throughput section
    python -m bench.sac_throughput --quick    # fewer repeats, README untouched

All in one run, side by side:
- matmul: a 2048 x 2048 float32 matmul's FLOP rate, the yardstick of what this machine can do.
- isolated update (batch 256 and 1024, the default networks): `SAC.update` on a fixed batch, many in
  one jitted `lax.scan`; FLOPs per update from XLA's cost analysis; achieved rate / matmul rate.
- the same matmuls alone: every dot of the update's HLO (the same shapes and dimension numbers), one
  after another in one jitted scan, with nothing else; the update's time over theirs is the share of the
  update spent in matrix products, its FLOP rate over the rate of a matmul of the same sizes
  (`own_matmul_ratio`, 1 = nothing but matmuls).
- fused loop at the default config (configs/train.yaml, configs/sac.yaml): `train_chunk` with
  learning from the first iteration; env steps/s, updates/s, its updates/s / the isolated update's
  at the same batch size, and the chunk's compile time.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import time

import jax
import jax.numpy as jnp

from bench import report
from jaxpursuit import config
from jaxpursuit.experiment import factories
from jaxpursuit.experiment.setup import Setup


def seconds(fn) -> float:
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - t0


def matmul_case(n: int = 2048):
    """(run, flops): one n x n float32 matmul."""
    a = jax.random.normal(jax.random.key(0), (n, n), jnp.float32)
    mm = jax.jit(lambda x: x @ x).lower(a).compile()
    return (lambda: mm(a)), 2 * n**3


# one instruction of an HLO module's text: name, element type, shape, opcode, operands, attributes
_INSTRUCTION = re.compile(r"^\s*(?:ROOT )?([\w.\-]+) = (\w+)\[([\d,]*)\]\S* ([\w\-]+)\(([^)]*)\)(.*)$")


def _dims(attrs: str, name: str) -> tuple[int, ...]:
    m = re.search(name + r"=\{([\d,]*)\}", attrs)
    return tuple(int(d) for d in m.group(1).split(",") if d) if m else ()


def hlo_dots(hlo: str) -> list[tuple[tuple[int, ...], tuple[int, ...], tuple]]:
    """(lhs shape, rhs shape, dot_general dimension numbers) of every dot in an HLO module's text."""
    shapes, dots = {}, []
    for line in hlo.splitlines():
        m = _INSTRUCTION.match(line)
        if not m:
            continue
        name, _, dims, op, operands, attrs = m.groups()
        shapes[name] = tuple(int(d) for d in dims.split(",") if d)
        if op == "dot":
            lhs, rhs = (o.strip() for o in operands.split(",")[:2])
            dn = ((_dims(attrs, "lhs_contracting_dims"), _dims(attrs, "rhs_contracting_dims")),
                  (_dims(attrs, "lhs_batch_dims"), _dims(attrs, "rhs_batch_dims")))
            dots.append((lhs, rhs, dn))
    return [(shapes[lhs], shapes[rhs], dn) for lhs, rhs, dn in dots]


def dots_case(dots: list, n_updates: int):
    """(run, flops per round of dots): the given dots alone, `n_updates` rounds in one jitted scan; each
    operand gets the previous round's (negligible) output added, so that no round can be hoisted."""
    keys = jax.random.split(jax.random.key(7), 2 * len(dots))
    operands = [(jax.random.normal(keys[2 * i], lhs), jax.random.normal(keys[2 * i + 1], rhs))
                for i, (lhs, rhs, _) in enumerate(dots)]
    flops = 0
    for lhs, rhs, ((lc, _), (lb, _)) in dots:
        batch, contract = math.prod(lhs[i] for i in lb), math.prod(lhs[i] for i in lc)
        flops += 2 * batch * contract * (math.prod(lhs) // (batch * contract)) * (math.prod(rhs) // (batch * contract))

    def many(carry):
        def body(c, _):
            total = jnp.zeros(())
            for (a, b), (_, _, dn) in zip(operands, dots, strict=True):
                total = total + jnp.sum(jax.lax.dot_general(a + c, b, dn))
            return total * 1e-30, None

        return jax.lax.scan(body, carry, None, length=n_updates)[0]

    compiled = jax.jit(many).lower(jnp.zeros(())).compile()
    return (lambda: compiled(jnp.zeros(()))), flops


def update_case(cfg, batch_size: int, n_updates: int = 50):
    """(run, flops per update): `n_updates` SAC updates on a fixed batch in one jitted scan."""
    setup = Setup.create(cfg)
    agent, env = setup.agent, setup.env
    hyper = factories.make_hyper(cfg.sac, env)
    k = jax.random.split(jax.random.key(1), 4)
    batch = {"obs": jax.random.normal(k[0], (batch_size, env.obs_size)),
             "action": jax.random.uniform(k[1], (batch_size, 2), minval=-1, maxval=1),
             "reward": jax.random.normal(k[2], (batch_size,)),
             "next_obs": jax.random.normal(k[3], (batch_size, env.obs_size)), "terminated": jnp.zeros(batch_size)}
    state = jax.jit(agent.init)(jax.random.key(0))  # one compilation, not one per eager op
    lowered = jax.jit(agent.update).lower(state, batch, jax.random.key(2), hyper)
    cost = lowered.compile().cost_analysis()
    flops = (cost[0] if isinstance(cost, list) else cost)["flops"]
    dots = hlo_dots(lowered.as_text(dialect="hlo"))

    def many(state, key):
        def body(s, k):
            return agent.update(s, batch, k, hyper)[0], None

        return jax.lax.scan(body, state, jax.random.split(key, n_updates))[0]

    compiled = jax.jit(many).lower(state, jax.random.key(3)).compile()
    return (lambda: compiled(state, jax.random.key(3))), flops, n_updates, dots_case(dots, n_updates)


def fused_case(cfg):
    """(run, info): one `train_chunk` of the default config, learning from the first iteration."""
    cfg = config.load(["train.learning_starts=0"], base=cfg)  # every iteration updates, as after warm-up
    setup = Setup.create(cfg)
    programs = setup.programs()
    init, train_chunk = programs.init, programs.chunk
    params = setup.stages[0].env_params
    hyper = factories.make_hyper(cfg.sac, setup.env)
    upi = jnp.int32(cfg.train.updates_per_iter)
    opponent = setup.stages[0].league  # B as the stage's b_mix says
    runner = [jax.jit(init)(setup.keys(), params)]  # a leading seed axis of one
    t0 = time.perf_counter()
    chunk = jax.jit(train_chunk).lower(runner[0], params, opponent, hyper, upi).compile()
    compile_s = time.perf_counter() - t0

    def run():
        runner[0], m = chunk(runner[0], params, opponent, hyper, upi)
        return m

    full = cfg.train.iters_per_chunk * cfg.train.updates_per_iter
    for _ in range(1 + math.ceil(cfg.sac.batch_size / (cfg.train.num_envs * cfg.train.iters_per_chunk))):
        updates = int(run()["updates"][0])  # warm-up chunks fill the buffer past a batch
        if updates == full:  # from now on every iteration updates
            break
    info = {"num_envs": cfg.train.num_envs, "updates_per_iter": cfg.train.updates_per_iter,
            "iters_per_chunk": cfg.train.iters_per_chunk, "batch_size": cfg.sac.batch_size, "compile_s": compile_s,
            "env_steps": cfg.train.num_envs * cfg.train.iters_per_chunk, "updates": updates}
    return run, info


def markdown(result: dict) -> str:
    m, mm, f = result["machine"], result["matmul_gflop_per_s"], result["fused"]
    rows = ["| measurement | updates/s | GFLOP/update | GFLOP/s | / matmul | / its own matmuls alone |",
            "|---|---:|---:|---:|---:|---:|"]
    for u in result["isolated"]:
        rows.append(f"| isolated update, batch {u['batch_size']} | {u['updates_per_s']:.1f} | "
                    f"{u['gflop_per_update']:.3f} | {u['gflop_per_s']:.1f} | {u['flop_ratio']:.2f} | "
                    f"{u['own_matmul_ratio']:.2f} |")
    rows.append(f"| 2048² float32 matmul | | | {mm:.1f} | 1.00 | |")
    head = (f"Measured {result['date']} with `python -m bench.sac_throughput` on {m['cpu_count']} CPU cores "
            f"({m['backend']}, jax {m['jax']}); networks {result['hidden']}; medians of {result['repeats']} "
            "interleaved rounds, ratios taken within a round.")
    fused = (f"Fused loop (default config: {f['num_envs']} envs, {f['updates_per_iter']} update per iteration, "
             f"batch {f['batch_size']}): {f['env_steps_per_s']:.3g} env steps/s, {f['updates_per_s']:.1f} updates/s "
             f"= {result['fused_over_isolated']:.2f} of the isolated update's rate; chunk compile "
             f"{f['compile_s']:.1f} s.")
    return "\n".join([head, "", *rows, "", fused])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one repeat each, README untouched")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds")
    report.add_update_flag(ap)
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    cfg = config.load()
    mm_run, mm_flops = matmul_case()
    updates = {b: update_case(cfg, b) for b in sorted({cfg.sac.batch_size, *(() if args.quick else (256, 1024))})}
    fused_run, fused = fused_case(cfg)
    # Rounds interleave every measurement, so that a slow spell of this shared machine hits all alike;
    # each ratio is taken within a round and the medians are reported.
    for run in (mm_run, *(u[0] for u in updates.values()), *(u[3][0] for u in updates.values())):
        seconds(run)  # warm
    rounds = []
    for _ in range(repeats):
        r = {"matmul": mm_flops / seconds(mm_run) / 1e9}
        for b, (run, _, n, (dots_run, _)) in updates.items():
            r[b] = n / seconds(run)
            r[f"{b}-dots"] = n / seconds(dots_run)  # rounds of the update's matmuls alone per second
        r["fused"] = seconds(fused_run)
        rounds.append(r)

    def med(f):
        return statistics.median(f(r) for r in rounds)

    matmul = med(lambda r: r["matmul"])
    isolated = [{"batch_size": b, "updates_per_s": med(lambda r, b=b: r[b]), "gflop_per_update": f / 1e9,
                 "gflop_per_s": med(lambda r, b=b, f=f: r[b] * f / 1e9),
                 "flop_ratio": med(lambda r, b=b, f=f: r[b] * f / 1e9 / r["matmul"]),
                 "matmul_gflop_per_update": d_f / 1e9,
                 "own_matmul_ratio": med(lambda r, b=b: r[b] / r[f"{b}-dots"])}
                for b, (_, f, _, (_, d_f)) in updates.items()]
    fused.update(env_steps_per_s=med(lambda r: fused["env_steps"] / r["fused"]),
                 updates_per_s=med(lambda r: fused["updates"] / r["fused"]))
    b0 = cfg.sac.batch_size
    result = {
        "benchmark": "sac_throughput", "date": time.strftime("%Y-%m-%d"), "repeats": repeats,
        "machine": report.machine(), "hidden": list(cfg.sac.hidden), "matmul_gflop_per_s": matmul,
        "isolated": isolated, "fused": fused,
        "flop_ratio": {str(u["batch_size"]): u["flop_ratio"] for u in isolated},
        "own_matmul_ratio": {str(u["batch_size"]): u["own_matmul_ratio"] for u in isolated},
        "fused_over_isolated": med(lambda r: fused["updates"] / r["fused"] / r[b0]),
        "targets": {"flop_ratio_min": 0.75, "fused_over_isolated_min": 0.9, "compile_s_max": 15.0},
    }
    result["targets_met"] = {
        "flop_ratio": {b: r >= 0.75 for b, r in result["flop_ratio"].items()},
        "fused_over_isolated": result["fused_over_isolated"] >= 0.9, "compile_s": fused["compile_s"] < 15.0}
    print(json.dumps(result, indent=1))
    if args.update_readme and not args.quick:
        report.write_section("sac_throughput", markdown(result))
    return result


if __name__ == "__main__":
    main()
