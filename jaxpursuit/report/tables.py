"""Tables of results in Markdown: a stage record in one line, the stage records like the paper's Tables 2-4,
and the cross-play matrix."""

from __future__ import annotations


def format_record(record: dict) -> str:
    a, b, t = record["A"], record["B"], record["ties"]
    seeds = f", mean of {record['seeds']} seeds" if "seeds" in record else ""
    text = (f"{record['episodes']} episodes{seeds}: A return {a['mean_return']:.1f}, "
            f"time ratio p1 {a['time_ratio']:.1%} "
            f"(B p3 {b['time_ratio']:.1%}, ties {t['time_ratio']:.1%}), episode ratio P1 {a['episode_ratio']:.1%} "
            f"(P3 {b['episode_ratio']:.1%}), collisions A {a['collision_rate']:.1%} B {b['collision_rate']:.1%}")
    if "win_rate" in a:  # records made before the outcome measures have none
        text += (f"; win/draw/loss {a['win_rate']:.0%}/{t['draw_rate']:.0%}/{b['win_rate']:.0%}, captures A "
                 f"{a['capture_rate']:.0%} B {b['capture_rate']:.0%}, standoffs {record['standoff_rate']:.0%}")
    if "clearance" in a:  # nor those made before the safety measures
        text += f"; A's clearance median {a['clearance']['median']:.2f} m, p5 {a['clearance']['p5']:.2f} m"
    if "shielded" in record:
        f = record["shielded"]
        text += (f"\nwith A's safety filter: P1 {f['A']['episode_ratio']:.1%}, collisions A "
                 f"{f['A']['collision_rate']:.1%} B {f['B']['collision_rate']:.1%}, win rate {f['A']['win_rate']:.0%}, "
                 f"intervention rate {f['A']['intervention_rate']:.2%} of A's steps, clearance p5 "
                 f"{f['A']['clearance']['p5']:.2f} m")
    return text


def results_markdown(stages: list[dict]) -> str:
    """The stage records laid out like the paper's Tables 2-4: a Car A and a Car B row per stage; with
    several seeds each cell is "mean ± sample standard deviation (ddof=1)" over the seeds."""
    rows = ["| after stage | car | time ratio | episode ratio | win rate | capture rate | collision rate | "
            "mean return | standoffs |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]

    def cell(rec: dict, car: str | None, key: str, fmt: str = ".1%") -> str:
        where, spread = (rec, rec.get("spread", {})) if car is None else (rec[car], rec.get("spread", {}).get(car, {}))
        if key not in where:  # a record made before the outcome measures
            return "–"
        text = format(where[key], fmt)
        return f"{text} ± {format(spread[key], fmt)}" if key in spread else text

    for s in stages:
        rec = s["eval"]
        rows.append(f"| {s['name']} | Car A | {cell(rec, 'A', 'time_ratio')} | {cell(rec, 'A', 'episode_ratio')} | "
                    f"{cell(rec, 'A', 'win_rate')} | {cell(rec, 'A', 'capture_rate')} | "
                    f"{cell(rec, 'A', 'collision_rate')} | {cell(rec, 'A', 'mean_return', '.1f')} | "
                    f"{cell(rec, None, 'standoff_rate')} |")
        rows.append(f"| {s['name']} | Car B | {cell(rec, 'B', 'time_ratio')} | {cell(rec, 'B', 'episode_ratio')} | "
                    f"{cell(rec, 'B', 'win_rate')} | {cell(rec, 'B', 'capture_rate')} | "
                    f"{cell(rec, 'B', 'collision_rate')} | | |")
        if rec["ties"]["time_ratio"] or rec["ties"]["episode_ratio"] or rec["ties"].get("draw_rate"):
            rows.append(f"| {s['name']} | ties / draws | {cell(rec, 'ties', 'time_ratio')} | "
                        f"{cell(rec, 'ties', 'episode_ratio')} | {cell(rec, 'ties', 'draw_rate')} | | | | |")
    ends = [until_line(s) for s in stages if "until" in s]
    return "\n".join(rows) + "\n" + ("\n" + "\n".join(ends) + "\n" if ends else "")


def until_line(stage: dict) -> str:
    """When a stage with `until` criteria ended: early at a check where all were met, or at its budget."""
    u = stage["until"]
    when = (f"ended early at check {u['checks']}, after {u['stage_env_steps']} of its {u['budget_env_steps']} env "
            "steps, all met" if u["met"] else
            f"ran its whole budget of {u['budget_env_steps']} env steps, not all met at its {u['checks']} checks")
    return f"- stage {stage['name']} ({'; '.join(u['criteria'])}): {when}."


def share(v: float | dict, fmt: str = ".0%") -> str:
    """A rate as the verdict tables show it; over several seeds (`report seeds`' {mean, ci, ...}) the mean
    with its interval."""
    if isinstance(v, dict):
        return f"{v['mean']:{fmt}} [{v['ci'][0]:{fmt}}, {v['ci'][1]:{fmt}}]"
    return f"{v:{fmt}}"


def verdict_rows(verdict: dict, filtered: dict | None = None) -> list[str]:
    """A player against each classical controller, as A and as B: P1 (P3), win / draw / loss, its
    collisions and the standoffs (one run's, or several seeds' with their intervals); with `filtered`
    (the same verdict with the player's safety filter on) also its P1 and collisions filtered and the
    filter's intervention rate (the share of its steps whose action the filter replaced)."""
    extra = " P1 filtered | collisions filtered | interventions |" if filtered else ""
    rows = ["| controller | as | P1 (P3 as B) | win | draw | loss | own collisions | standoffs |" + extra,
            "|---|---|---:|---:|---:|---:|---:|---:|" + "---:|" * (3 if filtered else 0)]
    for label, v in verdict.items():
        for side, p1 in (("A", v["P1_as_A"]), ("B", v["P1_as_B"])):
            if f"win_as_{side}" not in v:  # a matrix made before the outcome measures
                rows.append(f"| {label} | {side} | {share(p1)} | – | – | – | – | – |")
                continue
            row = f"| {label} | {side} | {share(p1)} | " + " | ".join(
                share(v[f"{k}_as_{side}"]) for k in ("win", "draw", "loss", "collision", "standoff")) + " |"
            if filtered:
                f = filtered[label]
                row += (f" {share(f[f'P1_as_{side}'])} | {share(f[f'collision_as_{side}'])} | "
                        f"{share(f[f'intervention_as_{side}'], '.2%')} |")
            rows.append(row)
    return rows


def verdict_markdown(record: dict) -> str:
    """`evaluate league=true`'s table (with `shield=true`, the filtered columns beside the raw ones)."""
    shielded = record.get("shielded", {})
    head = f"against the classical controllers, {record['episodes']} episodes each way\n"
    if "over_seeds" not in record:
        return "\n".join([f"# {record['final']} {head}",
                          *verdict_rows(record["verdict"], shielded.get("verdict"))]) + "\n"
    finals = record["finals"]
    lines = [f"# The final actors of {len(finals)} seeds {head}", "## Over the seeds: mean [95% interval]\n",
             *verdict_rows(record["over_seeds"], shielded.get("over_seeds")), ""]
    filtered = shielded.get("per_seed") or [None] * len(finals)
    for final, verdict, f in zip(finals, record["per_seed"], filtered, strict=True):
        lines += [f"## {final}\n", *verdict_rows(verdict, f), ""]
    return "\n".join(lines)


def matrix_markdown(record: dict) -> str:
    names = record["players"]
    head = "| A \\ B | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"

    def table(key: str, source: dict = record, fmt: str = ".0%") -> str:
        rows = [f"| {a} | " + " | ".join(format(v, fmt) for v in source[key][i]) + " |" for i, a in enumerate(names)]
        return head + "\n".join(rows) + "\n"

    final = record["final"]
    lines = [f"# Cross-play, {record['episodes']} episodes per pairing (rows play A, columns B)\n",
             "## P1 of A (episode ratio, eq 33)\n", table("P1_A")]
    for key, title in (("win_A", "A's win rate (P1's rule, and A did not collide)"),
                       ("draw", "draws (neither won)"), ("win_B", "B's win rate (A's loss rate)"),
                       ("capture_A", "A's capture rate"), ("standoff", "standoffs")):
        if key in record:
            lines += [f"## {title}\n", table(key)]
    lines += ["## A's collision rate\n", table("collision_A"), "## B's collision rate\n", table("collision_B")]
    if "shielded" in record:
        f = record["shielded"]
        lines += [f"## With the safety filter on for {', '.join(f['filtered'])}\n", "### A's collision rate\n",
                  table("collision_A", f), "### B's collision rate\n", table("collision_B", f),
                  "### A's intervention rate (share of A's steps filtered)\n", table("intervention_A", f, ".1%"),
                  "### B's intervention rate\n", table("intervention_B", f, ".1%")]
    lines += [f"## {final} against the classical controllers\n",
              *verdict_rows(record["final_vs_classical"], record.get("shielded", {}).get("final_vs_classical"))]
    return "\n".join(lines) + "\n"


def exploit_markdown(record: dict) -> str:
    """`evaluate exploit=true`'s table: the frozen final actor against its best response, both ways."""
    rows = [f"# {record['run']}'s final actor against a best response trained {record['exploit_steps']} env steps "
            "against it\n", "| the final actor | P1 (P3 as B) | win | own collisions | standoffs |",
            "|---|---:|---:|---:|---:|"]
    for key, side in (("frozen_as_A", "as A, the best response B"), ("frozen_as_B", "as B, the best response A")):
        v = record[key]
        rows.append(f"| {side} | {v['episode_ratio']:.0%} | {v['win_rate']:.0%} | {v['collision_rate']:.0%} | "
                    f"{v['standoff_rate']:.0%} |")
    return "\n".join(rows) + "\n"
