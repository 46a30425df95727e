"""A plain install: the wheel carries configs/ (through the link jaxpursuit/configs) and the shipped policy,
so that, installed where the checkout is not importable, it trains, evaluates and exports."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

from conftest import TINY_SHAPE

ROOT = Path(__file__).resolve().parents[1]


def test_the_built_wheel_trains_evaluates_and_exports_without_the_checkout(tmp_path):
    wheels = tmp_path / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(ROOT),
                            "-w", str(wheels)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = wheels.glob("jaxpursuit-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {f"jaxpursuit/configs/{n}.yaml" for n in ("train", "env", "sac", "crossq", "curriculum",
                                                      "protocols/paper", "protocols/league")} <= set(names)
    assert "jaxpursuit/runs/shipped/stageall-seed0/policy.msgpack" in names
    site = tmp_path / "site"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
                              str(wheel)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert install.returncode == 0, install.stderr[-3000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    run = [*TINY_SHAPE, "train.total_env_steps=64", "run.name=plain"]
    code = f"""
import json, sys
import jaxpursuit
import jaxpursuit.config
from jaxpursuit import evaluate, export, train
assert jaxpursuit.__file__.startswith({str(site)!r}), jaxpursuit.__file__
summary = train.main({run!r})
assert jaxpursuit.config.load(["protocol=paper"]).env.obs_mode == "paper"  # the presets came with the wheel
record = evaluate.main(["run=shipped", "out=shipped-eval.json"])  # 100 episodes: test_policy's program
export.main(["run=shipped", "out=actor.npz"])
print(json.dumps({{"complete": summary["complete"], "episodes": record["episodes"]}}))
"""
    # PYTHONPATH puts the installed wheel before the editable checkout; the run starts in another folder
    env = {**__import__("os").environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=work, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"complete": True, "episodes": 100}
    assert (work / "runs" / "plain" / "config.yaml").exists() and (work / "actor.npz").stat().st_size > 10_000
    assert (work / "shipped-eval.json").exists()
