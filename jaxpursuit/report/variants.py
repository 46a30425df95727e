"""Stage VI trained several ways from one end of stage V: which B, which reward; one record per variant.

    python -m jaxpursuit.train stage=I..V run.name=base                              # once
    python -m jaxpursuit.train stage=VI curriculum.init_from=runs/base run.name=<name> <overrides>
    python -m jaxpursuit.evaluate run=runs/<name> league=true                        # for each variant
    python -m jaxpursuit.report variants OUT.json name=RUN_DIR ...                    # this file

For each variant: its stage VI's settings (read from its saved config.yaml; `vi_env` is the stage's own
env values whole), its end-of-VI evaluation (the final actor against A after V, VI's 100 episodes) and its
final actor against each classical controller as A and as B (its league/league.json).
"""

import json
from pathlib import Path

import yaml

from jaxpursuit.runs.atomic import write_json_atomic


def vi_settings(run: Path) -> dict:
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    vi = cfg["curriculum"]["stages"]["VI"]
    env = vi.get("env") or {}
    penalty = vi.get("collision_penalty")
    return {"league": bool(vi.get("league", False)), "k_rel": float(env.get("k_rel", 0.0)),
            "stall_cost": float(env.get("stall_cost", 0.0)), "capture_reward": float(env.get("capture_reward", 0.0)),
            "v_min": float(env.get("v_min", cfg["env"]["v_min"])),
            "collision_penalty": float(cfg["env"]["collision_penalty"] if penalty is None else penalty),
            "vi_env": env}


def pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def markdown(result: dict) -> str:
    """The Results page's table of the variants: against A after V, and against proportional navigation."""
    lines = ["| variant | VI's B | k_rel | stall_cost | capture_reward | collision_penalty | v_min | P1 vs A(V) "
             "| win vs A(V) | A collisions | standoffs | P1 as A vs PN | win as A vs PN | A collisions vs PN "
             "| P3 as B vs PN |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v in result["variants"]:
        e, pn = v["vi_eval"], v["versus_controllers"]["prop. navigation"]
        lines.append(f"| {v['variant']} | {'league' if v['league'] else 'A after V'} | {v['k_rel']:g} | "
                     f"{v['stall_cost']:g} | {v.get('capture_reward', 0.0):g} | {v.get('collision_penalty', 50.0):g} | "
                     f"{v.get('v_min', 0.0):g} | "
                     f"{pct(e['A']['episode_ratio'])} | {pct(e['A']['win_rate'])} | {pct(e['A']['collision_rate'])} | "
                     f"{pct(e['standoff_rate'])} | {pct(pn['P1_as_A'])} | {pct(pn['win_as_A'])} | "
                     f"{pct(pn['collision_as_A'])} | {pct(pn['P1_as_B'])} |")
    return "\n".join(lines)


def collect(out: Path, runs: dict[str, Path]) -> dict:
    variants = []
    for name, run in runs.items():
        summary = json.loads((run / "summary.json").read_text())
        league = json.loads((run / "league" / "league.json").read_text())
        variants.append({"variant": name, **vi_settings(run), "vi_eval": summary["stages"][-1]["eval"],
                         "versus_controllers": league["verdict"]})
    result = {"command": "python -m jaxpursuit.report variants " + str(out) + " " +
              " ".join(f"{k}={v}" for k, v in runs.items()), "variants": variants}
    write_json_atomic(out, result)
    return result

