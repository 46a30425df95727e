"""Learning curves: a valid, non-trivial PNG from hand-made metrics of a curriculum, a seeds and a
baseline run; clear errors for bad input."""

import json

import numpy as np
import pytest

from jaxpursuit import plotting
from jaxpursuit.report import curves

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
    for x in curves.X_AXES:
        out = curves.learning_curves(runs, tmp_path / "plots" / f"fig6_{x}.png", x=x)
        assert out.read_bytes().startswith(PNG)
        assert not list(out.parent.glob(".*"))  # no temporary file left behind


def test_learning_curves_draw_the_smoothed_return_and_a_sample_sd_band(tmp_path):
    run = write_run(tmp_path / "seeds", ["I", "II"], per_seed=True)
    ax = curves.learning_curves_figure([run], labels=["seeds"]).axes[0]
    lines = [r for r in json.loads("[" + ",".join((run / "metrics.jsonl").read_text().splitlines()[:-1]) + "]")
             if r["episodes"] > 0]
    ys, stages = np.array([r["mean_return"] for r in lines]), [r["stage"] for r in lines]
    smoothed = next(line for line in ax.lines if line.get_label() == "seeds")
    np.testing.assert_allclose(smoothed.get_xdata(), np.cumsum([r["episodes"] for r in lines]))
    np.testing.assert_allclose(smoothed.get_ydata(), curves.smooth_stages(ys, stages, max(1, len(ys) // 20)))
    # each chunk's two seeds are mean -+ 1: the band is one sample sd (sqrt 2) each side, not the population's 1
    v = ax.collections[0].get_paths()[0].vertices  # the band's polygon: one edge forwards, the other back
    n = len(smoothed.get_xdata())
    for edge in (v[1 : n + 1], v[n + 2 : 2 * n + 2][::-1]):
        np.testing.assert_allclose(edge[:, 0], smoothed.get_xdata())
        np.testing.assert_allclose(np.abs(edge[:, 1] - smoothed.get_ydata()), np.sqrt(2), rtol=1e-6)


def test_smooth_keeps_length_and_constants():
    y = np.array([1.0, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(curves.smooth(y, 3), y)
    np.testing.assert_allclose(curves.smooth(np.array([0.0, 3.0, 0.0]), 3), [1.5, 1.0, 1.5])
    # Within each stage only: the step between stages stays a step.
    got = curves.smooth_stages(np.array([0.0, 0.0, 0.0, 9.0, 9.0]), ["I", "I", "I", "II", "II"], 3)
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


def test_seed_curves_draw_each_groups_mean_and_the_range_of_its_seeds(tmp_path):
    groups = [[write_run(tmp_path / f"{name}{k}", stages) for k in range(3)]
              for name, stages in (("prog", ["I", "II"]), ("base", ["baseline", "baseline"]))]
    fig = curves.seed_curves_figure(groups, ["progressive", "non-progressive"])
    ax = fig.axes[0]
    assert [line.get_label() for line in ax.get_lines()] == ["progressive (3 seeds)", "non-progressive (3 seeds)"]
    assert len(ax.collections) == 2  # one band per curve
    # the seeds are the same hand-made run here (one rng seed), so their mean is each one's smoothed curve
    lines = [json.loads(x) for x in (groups[0][0] / "metrics.jsonl").read_text().splitlines()[:-1]]
    kept = [r for r in lines if r["episodes"] > 0]
    ys = curves.smooth_stages(np.array([r["mean_return"] for r in kept]), [r["stage"] for r in kept],
                              max(1, len(kept) // 20))
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), ys)
    out = plotting.main([f"runs={','.join(str(r) for g in groups for r in g)}", "seeds=3",
                         "labels=progressive,non-progressive", f"out={tmp_path / 'fig6.png'}"])
    assert out.read_bytes().startswith(PNG)
    with pytest.raises(SystemExit, match="seeds: 6 runs do not split into curves of 4 seeds each"):
        plotting.main([f"runs={','.join(str(r) for g in groups for r in g)}", "seeds=4", f"out={tmp_path / 'x.png'}"])
    with pytest.raises(SystemExit, match="labels: 1 labels for 2 curves"):
        plotting.main([f"runs={','.join(str(r) for g in groups for r in g)}", "seeds=3", "labels=a",
                       f"out={tmp_path / 'x.png'}"])
