"""Stage VI trained several ways from one end of stage V: which B, which reward; one record per variant.

    python -m jaxpursuit.train stage=I..V run.name=base                              # once
    python -m jaxpursuit.train stage=VI curriculum.init_from=runs/base run.name=<name> <overrides>
    python -m jaxpursuit.evaluate run=runs/<name> league=true                        # for each variant
    python docs/results/variants.py OUT.json name=RUN_DIR ...                         # this file

For each variant: the overrides its config has beyond the defaults of stage VI (read from its saved
config.yaml), its end-of-VI evaluation (the final actor against A after V, VI's 100 episodes) and its
final actor against each classical controller as A and as B (its league/league.json).
"""

import json
import sys
from pathlib import Path

import yaml


def vi_settings(run: Path) -> dict:
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    vi = cfg["curriculum"]["stages"]["VI"]
    return {"league": bool(vi.get("league", False)), "k_rel": float(vi.get("env", {}).get("k_rel", 0.0)),
            "stall_cost": float(vi.get("env", {}).get("stall_cost", 0.0))}


def main(out: Path, runs: dict[str, Path]) -> dict:
    variants = []
    for name, run in runs.items():
        summary = json.loads((run / "summary.json").read_text())
        league = json.loads((run / "league" / "league.json").read_text())
        variants.append({"variant": name, **vi_settings(run), "vi_eval": summary["stages"][-1]["eval"],
                         "versus_controllers": league["verdict"]})
    result = {"command": "python docs/results/variants.py " + str(out) + " " +
              " ".join(f"{k}={v}" for k, v in runs.items()), "variants": variants}
    out.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit("usage: python docs/results/variants.py OUT.json name=RUN_DIR ...")
    pairs = dict(a.split("=", 1) for a in sys.argv[2:])
    print(json.dumps(main(Path(sys.argv[1]), {k: Path(v) for k, v in pairs.items()}), indent=1)[:3000])
