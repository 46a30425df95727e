"""`metrics.jsonl`: one JSON line per chunk, each appended whole and fsynced."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from jaxpursuit.runs.atomic import write_text_atomic


class MetricsLog:
    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def append(self, record: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def lines(self) -> tuple[list[dict], list[int]]:
        """(the records, the 1-based numbers of the lines that are no JSON object). A kill mid-append
        can cut only the last line; a bad line elsewhere is damage, and the lines after it still count."""
        if not self.path.exists():
            return [], []
        records, bad = [], []
        for number, line in enumerate(self.path.read_text().splitlines(), start=1):
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                record = None
            if isinstance(record, dict):
                records.append(record)
            else:
                bad.append(number)
        return records, bad

    def read(self) -> list[dict]:
        """Every record that reads back, in file order."""
        return self.lines()[0]

    def truncate(self, chunks: int) -> None:
        """Keep the records of the first `chunks` chunks (those the checkpoint being resumed has seen);
        drop a line cut by a kill, and say so where a line other than the last one was unreadable."""
        records, bad = self.lines()
        total = len(records) + len(bad)
        damaged = [n for n in bad if n != total]
        if damaged:
            print(f"warning: {self.path}: line(s) {damaged} are not JSON records and are dropped; the other "
                  f"lines are kept", file=sys.stderr)
        kept = [r for r in records if r.get("chunk", 0) <= chunks]
        write_text_atomic(self.path, "".join(json.dumps(r) + "\n" for r in kept))
