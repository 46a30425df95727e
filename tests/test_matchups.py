"""report.matchups: a head to head combined over seed pairs gives each run its own figures as A and as B
(read from the right side of the right records), exploit records combine per side, and bad input stops
with one line naming what is wrong."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxpursuit.report import __main__ as report_cli
from jaxpursuit.report import intervals, matchups

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_EXPLOIT = ROOT / "docs" / "results" / "exploit-shipped" / "exploit.json"


def record(p1_a: float, p1_b: float, crash_a: float, crash_b: float, standoff: float = 0.0) -> dict:
    """An eval record's figures as `metrics.summarise_seeds` lays them out (A's and B's sides)."""
    return {"episodes": 100, "standoff_rate": standoff,
            "A": {"episode_ratio": p1_a, "win_rate": p1_a - 0.1, "collision_rate": crash_a},
            "B": {"episode_ratio": p1_b, "win_rate": p1_b - 0.1, "collision_rate": crash_b},
            "ties": {"draw_rate": 0.0}}


def write(tmp_path: Path, name: str, rec: dict) -> Path:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(rec))
    return path


def test_head_to_head_reads_each_run_from_its_own_side(tmp_path):
    # The progressive run plays A in p*.json, B in n*.json: its P3 as B is B's episode ratio there.
    prog_a = [write(tmp_path, f"p{i}", record(0.8 + i / 100, 0.2 - i / 100, 0.1, 0.3)) for i in range(3)]
    base_a = [write(tmp_path, f"n{i}", record(0.3 + i / 100, 0.7 - i / 100, 0.4, 0.05, 0.02)) for i in range(3)]
    out = tmp_path / "h2h.json"
    result = report_cli.main(["headtohead", str(out), "progressive=" + ",".join(map(str, prog_a)),
                              "non-progressive=" + ",".join(map(str, base_a))])
    assert json.loads(out.read_text()) == result and result["seeds"] == 3
    prog, base = result["players"]["progressive"], result["players"]["non-progressive"]
    assert prog["as_A"]["episode_ratio"]["per_seed"] == pytest.approx([0.8, 0.81, 0.82])
    assert prog["as_B"]["episode_ratio"]["per_seed"] == pytest.approx([0.7, 0.69, 0.68])
    assert prog["as_B"]["collision_rate"]["mean"] == pytest.approx(0.05)
    assert base["as_A"]["collision_rate"]["mean"] == pytest.approx(0.4)
    assert base["as_B"]["episode_ratio"]["min"] == pytest.approx(0.18)
    assert prog["as_A"]["standoff_rate"]["mean"] == 0.0 and prog["as_B"]["standoff_rate"]["mean"] == pytest.approx(0.02)
    low, high = prog["as_A"]["episode_ratio"]["ci"]
    assert (low, high) == pytest.approx(intervals.interval([0.8, 0.81, 0.82]))
    assert low <= np.mean([0.8, 0.81, 0.82]) <= high
    table = matchups.markdown(result).splitlines()
    assert table[0].startswith("| player | as | P1 (P3 as B) | worst seed")
    assert table[2].startswith("| progressive | A | 81% [80%, 82%] | 80% |")
    assert table[5].startswith("| non-progressive | B | 19% [18%, 20%] | 18% |")


def test_exploit_combines_each_side_over_seeds(tmp_path):
    one = json.loads(SHIPPED_EXPLOIT.read_text())
    other = {**one, "frozen_as_A": {**one["frozen_as_A"], "episode_ratio": 0.55}}
    files = [SHIPPED_EXPLOIT, write(tmp_path, "e1", other)]
    result = matchups.exploit(tmp_path / "exploit.json", files)
    actor = result["players"]["final actor"]
    assert actor["as_A"]["episode_ratio"]["per_seed"] == pytest.approx([0.65, 0.55])
    assert actor["as_B"]["episode_ratio"]["mean"] == pytest.approx(one["frozen_as_B"]["episode_ratio"])
    assert result["exploit_steps"] == one["exploit_steps"] and len(result["wall_s"]) == 2


def test_bad_input_stops_in_one_line(tmp_path):
    with pytest.raises(SystemExit, match="seeds: an interval needs at least 2 seeds"):
        report_cli.main(["exploit", str(tmp_path / "x.json"), str(SHIPPED_EXPLOIT)])
    a = write(tmp_path, "a", record(0.8, 0.2, 0.1, 0.1))
    with pytest.raises(SystemExit, match="headtohead: prog has 2 records as A and base 1"):
        report_cli.main(["headtohead", str(tmp_path / "h.json"), f"prog={a},{a}", f"base={a}"])
    with pytest.raises(SystemExit, match="headtohead: two players"):
        report_cli.main(["headtohead", str(tmp_path / "h.json"), f"prog={a},{a}"])
