"""Tables of results in Markdown: a stage record in one line, the stage records like the paper's Tables 2-4,
and the cross-play matrix."""

from __future__ import annotations


def format_record(record: dict) -> str:
    a, b, t = record["A"], record["B"], record["ties"]
    seeds = f", mean of {record['seeds']} seeds" if "seeds" in record else ""
    return (f"{record['episodes']} episodes{seeds}: A return {a['mean_return']:.1f}, "
            f"time ratio p1 {a['time_ratio']:.1%} "
            f"(B p3 {b['time_ratio']:.1%}, ties {t['time_ratio']:.1%}), episode ratio P1 {a['episode_ratio']:.1%} "
            f"(P3 {b['episode_ratio']:.1%}), collisions A {a['collision_rate']:.1%} B {b['collision_rate']:.1%}")


def results_markdown(stages: list[dict]) -> str:
    """The stage records laid out like the paper's Tables 2-4: a Car A and a Car B row per stage; with
    several seeds each cell is "mean ± sample standard deviation (ddof=1)" over the seeds."""
    rows = ["| after stage | car | time ratio | episode ratio | collision rate | mean return |",
            "|---|---|---:|---:|---:|---:|"]

    def cell(rec: dict, car: str, key: str, fmt: str = ".1%") -> str:
        text = format(rec[car][key], fmt)
        return f"{text} ± {format(rec['spread'][car][key], fmt)}" if "spread" in rec else text

    for s in stages:
        rec = s["eval"]
        rows.append(f"| {s['name']} | Car A | {cell(rec, 'A', 'time_ratio')} | {cell(rec, 'A', 'episode_ratio')} | "
                    f"{cell(rec, 'A', 'collision_rate')} | {cell(rec, 'A', 'mean_return', '.1f')} |")
        rows.append(f"| {s['name']} | Car B | {cell(rec, 'B', 'time_ratio')} | {cell(rec, 'B', 'episode_ratio')} | "
                    f"{cell(rec, 'B', 'collision_rate')} | |")
        if rec["ties"]["time_ratio"] or rec["ties"]["episode_ratio"]:
            rows.append(f"| {s['name']} | ties | {cell(rec, 'ties', 'time_ratio')} | "
                        f"{cell(rec, 'ties', 'episode_ratio')} | | |")
    return "\n".join(rows) + "\n"


def matrix_markdown(record: dict) -> str:
    names = record["players"]
    head = "| A \\ B | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"

    def table(key: str) -> str:
        rows = [f"| {a} | " + " | ".join(f"{v:.0%}" for v in record[key][i]) + " |" for i, a in enumerate(names)]
        return head + "\n".join(rows) + "\n"

    final = record["final"]
    lines = [f"# Cross-play, {record['episodes']} episodes per pairing (rows play A, columns B)\n",
             "## P1 of A (episode ratio, eq 33)\n", table("P1_A"), "## A's collision rate\n", table("collision_A"),
             "## B's collision rate\n", table("collision_B"),
             f"## {final} against the classical controllers\n",
             "| controller | P1 as A | P1 as B | beats it both ways |\n|---|---:|---:|---|"]
    for label, v in record["final_vs_classical"].items():
        lines.append(f"| {label} | {v['P1_as_A']:.0%} | {v['P1_as_B']:.0%} | {'yes' if v['beats'] else 'no'} |")
    return "\n".join(lines) + "\n"
