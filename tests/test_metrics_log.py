"""metrics.jsonl: a line cut by a kill is dropped, a damaged line elsewhere does not take the good lines
after it with it, and truncating to a checkpoint keeps exactly the chunks it has seen."""

import json

from jaxpursuit.runs.metrics_log import MetricsLog


def test_a_bad_line_in_the_middle_keeps_the_lines_after_it(tmp_path, capsys):
    log = MetricsLog(tmp_path / "metrics.jsonl")
    for chunk in (1, 2):
        log.append({"chunk": chunk})
    with open(log.path, "a") as f:
        f.write("{\"chunk\": 3, \"ret\n")  # damaged in place
    for chunk in (4, 5):
        log.append({"chunk": chunk})
    with open(log.path, "a") as f:
        f.write("{\"chunk\": 6")  # cut by a kill mid-append
    assert [r["chunk"] for r in log.read()] == [1, 2, 4, 5]
    assert log.lines()[1] == [3, 6]
    log.truncate(4)
    assert [json.loads(line)["chunk"] for line in log.path.read_text().splitlines()] == [1, 2, 4]
    assert "line(s) [3]" in capsys.readouterr().err  # the damage is named; the cut last line is expected


def test_truncate_of_a_clean_log_says_nothing(tmp_path, capsys):
    log = MetricsLog(tmp_path / "metrics.jsonl")
    for chunk in (1, 2, 3):
        log.append({"chunk": chunk, "stage": "I"})
    log.truncate(2)
    assert log.read() == [{"chunk": 1, "stage": "I"}, {"chunk": 2, "stage": "I"}]
    assert capsys.readouterr().err == ""
    assert MetricsLog(tmp_path / "none.jsonl").read() == []
