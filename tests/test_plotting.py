"""Learning curves: a valid, non-trivial PNG from hand-made metrics of a curriculum, a seeds and a
baseline run; clear errors for bad input."""

import json

import numpy as np
import pytest

from jaxpursuit import plotting

PNG = b"\x89PNG\r\n\x1a\n"


def write_run(path, stages, per_seed=False):
    path.mkdir(parents=True)
    lines, chunk = [], 0
    rng = np.random.default_rng(0)
    for stage in stages:
        for _ in range(30):
            chunk += 1
            rec = {"chunk": chunk, "stage": stage, "env_steps": 8000 * chunk, "episodes": int(rng.integers(0, 30)),
                   "mean_return": float(chunk + rng.normal())}
            if per_seed:
                rec["per_seed"] = {"mean_return": [rec["mean_return"] - 1, rec["mean_return"] + 1]}
            lines.append(json.dumps(rec))
    (path / "metrics.jsonl").write_text("\n".join(lines) + "\n" + '{"chunk": 99, "cut')  # a torn last line
    return path


def test_learning_curves_write_a_png(tmp_path):
    runs = [write_run(tmp_path / "prog", ["I", "II", "III"]), write_run(tmp_path / "base", ["baseline"]),
            write_run(tmp_path / "seeds", ["I", "II"], per_seed=True)]
    for x in plotting.X_AXES:
        out = plotting.learning_curves(runs, tmp_path / "plots" / f"fig6_{x}.png", x=x)
        data = out.read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000
        assert not list(out.parent.glob(".*"))  # no temporary file left behind


def test_smooth_keeps_length_and_constants():
    y = np.array([1.0, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(plotting.smooth(y, 3), y)
    np.testing.assert_allclose(plotting.smooth(np.array([0.0, 3.0, 0.0]), 3), [1.5, 1.0, 1.5])
    # Within each stage only: the step between stages stays a step.
    got = plotting.smooth_stages(np.array([0.0, 0.0, 0.0, 9.0, 9.0]), ["I", "I", "I", "II", "II"], 3)
    np.testing.assert_allclose(got, [0.0, 0.0, 0.0, 9.0, 9.0])


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="runs: .* no metrics.jsonl"):
        plotting.main([f"runs={tmp_path}", f"out={tmp_path / 'x.png'}"])
    run = write_run(tmp_path / "r", ["I"])
    with pytest.raises(SystemExit, match="labels"):
        plotting.main([f"runs={run}", f"out={tmp_path / 'x.png'}", "labels=a,b"])
    with pytest.raises(SystemExit, match="x must be"):
        plotting.main([f"runs={run}", f"out={tmp_path / 'x.png'}", "x=time"])
    assert plotting.main([f"runs={run}", f"out={tmp_path / 'x.png'}"]).exists()
