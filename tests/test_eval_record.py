"""Where the evaluation jobs write (jaxpursuit/jobs/eval_record.py)."""

from __future__ import annotations

from pathlib import Path

from jaxpursuit import config
from jaxpursuit.jobs import eval_record


def test_a_job_writes_where_out_says_else_in_its_folder_with_the_filter_inside():
    home = Path("runs/x/league")
    assert eval_record.job_dir(home, config.TEST, None, False) == home
    assert eval_record.job_dir(home, config.TEST, None, True) == home / eval_record.SHIELD
    assert eval_record.job_dir(home, config.VALIDATION, None, True) == home / config.VALIDATION / eval_record.SHIELD
    # out= is taken as given, even where it names the default folder: the filtered records go there
    assert eval_record.job_dir(home, config.TEST, home, True) == home
    assert eval_record.job_dir(home, config.TEST, Path("elsewhere"), True) == Path("elsewhere")
