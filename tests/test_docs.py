"""The documentation: the site builds with --strict, and every results table shows its committed files' numbers.

The convention (docs/results.md, "How the tables are checked"): a line

    <!-- results: docs/results/stageall-seed0.json docs/results/targets.json -->

before a table names the committed files its numbers come from (JSON or YAML, paths from the repository
root). It covers every table after it up to the next heading or the next such line; `; unchecked: <column>,
...` after the paths exempts columns that are computed from the file rather than stored in it. For every
number in a body cell (code spans aside):
- it must be one of the files' numbers as shown: 96.4% is a stored 0.964 (or 96.4) to the shown decimal,
  5.08e+05 is 508184, 688 MB is 687.5;
- when a row's first cell names a record of a file (a mapping with that `name` or any other field of that
  value, or what is stored under that key), that file's numbers for the row are that record's only, and a
  file with records for some rows of a table has nothing to say for its other rows: a number moved to
  another stage's row fails;
- a "met" / "not met" cell must agree with the `targets` of the row's record (docs/results/targets.json),
  evaluated on the row's record of the results file, where the files hold targets for the row.
Every table with a number in its body must have such a line, and every file it names must be committed.
"""

from __future__ import annotations

import ast
import json
import math
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from jaxpursuit.report import intervals

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "bench" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

MARKER = re.compile(r"<!--\s*results:\s*(?P<body>.*?)\s*-->")
HEADING = re.compile(r"^#{1,6}\s")
FENCE = re.compile(r"^\s*(```|~~~)")
CODE_SPAN = re.compile(r"`[^`]*`")
NUMBER = re.compile(r"(?<![\w.])(?P<sign>[-+−])?(?P<int>\d{1,3}(?:,\d{3})+|\d+)(?P<frac>\.\d+)?"
                    r"(?:[eE](?P<exp>[-+]?\d+))?(?P<pct>%)?(?![\w.]|\.\d)")


# ---------------------------------------------------------------------------------------------- parsing


@dataclass
class Table:
    page: Path
    line: int  # 1-based line of the header
    header: list[str]
    rows: list[list[str]]
    files: list[str] = field(default_factory=list)
    unchecked: list[str] = field(default_factory=list)
    section: str = ""  # the text from the section's heading to the table


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def tables(text: str, page: Path = ROOT / "README.md") -> list[Table]:
    """The markdown tables of a page outside code blocks, each with the marker that covers it."""
    lines = text.splitlines()
    found, marker, section, fenced, i = [], None, [], False, 0
    while i < len(lines):
        line = lines[i]
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and HEADING.match(line):
            marker, section = None, []
        elif not fenced and (m := MARKER.match(line.strip())):
            marker = m.group("body")
        elif (not fenced and line.lstrip().startswith("|") and i + 1 < len(lines)
              and re.fullmatch(r"\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*", lines[i + 1])):
            j = i + 2
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                j += 1
            t = Table(page, i + 1, _cells(line), [_cells(r) for r in lines[i + 2:j]], section="\n".join(section))
            if marker is not None:
                paths, _, rest = marker.partition(";")
                t.files = paths.split()
                if rest.strip().startswith("unchecked:"):
                    t.unchecked = [c.strip() for c in rest.strip()[len("unchecked:"):].split(",")]
            found.append(t)
            section.extend(lines[i:j])
            i = j
            continue
        section.append(line)
        i += 1
    return found


@dataclass
class Shown:
    text: str
    value: float
    half: float  # half a unit of the last digit shown
    percent: bool


def numbers(cell: str) -> list[Shown]:
    """The numbers a cell shows, code spans and markdown emphasis aside."""
    cell = CODE_SPAN.sub(" ", cell).replace("**", "").replace("\\", "")
    out = []
    for m in NUMBER.finditer(cell):
        digits = m.group("int").replace(",", "") + (m.group("frac") or "")
        value = float(digits) * (-1 if m.group("sign") in ("-", "−") else 1)
        decimals = len(m.group("frac") or ".")-1
        exp = int(m.group("exp") or 0)
        value *= 10.0 ** exp
        out.append(Shown(m.group(0), value, 0.5 * 10.0 ** (exp - decimals), bool(m.group("pct"))))
    return out


# ---------------------------------------------------------------------------------------------- the files


def load(path: str):
    p = ROOT / path
    return json.loads(p.read_text()) if p.suffix == ".json" else yaml.safe_load(p.read_text())


def leaves(node) -> list[float]:
    if isinstance(node, bool):
        return []
    if isinstance(node, (int, float)):
        return [float(node)] if math.isfinite(node) else []
    items = node.values() if isinstance(node, dict) else node if isinstance(node, list) else []
    return [x for item in items for x in leaves(item)]


def _same(shown: Shown, x: float) -> bool:
    return abs(shown.value - x) <= shown.half * (1 + 1e-9) + 1e-12 * abs(x)


def _key_matches(key: str, value) -> bool:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        return False
    if isinstance(value, str):
        return value.strip() == key
    shown = numbers(key)
    return len(shown) == 1 and shown[0].text == key and _same(shown[0], float(value))


def records(node, key: str) -> list:
    """What a file holds about a row whose first cell is `key`: the mappings with a field of that value,
    and whatever is stored under that key (a mapping or a number)."""
    found = []

    def walk(n, under: str | None = None):
        if under == key:
            found.append(n)
        elif isinstance(n, dict) and any(_key_matches(key, v) for v in n.values()):
            found.append(n)
        if isinstance(n, dict):
            for k, v in n.items():
                walk(v, str(k))
        elif isinstance(n, list):
            for v in n:
                walk(v)

    walk(node)
    return found


def found_in(shown: Shown, values: list[float]) -> bool:
    scale = (1.0, 100.0) if shown.percent else (1.0,)
    return any(_same(shown, x * s) for x in values for s in scale)


def resolve(record, path: str):
    for part in path.split("."):
        if not isinstance(record, dict) or part not in record:
            return None
        record = record[part]
    return record


def per_seed(record, path: str) -> list[float] | None:
    """The per-seed values of a several-seed record's figure at `path`: a stage record's "per_seed"
    records (python -m jaxpursuit.report seeds' results.json), or a figure's own "per_seed" (its
    seeds.json); None for one seed."""
    head, _, rest = path.partition(".")
    node = record.get(head) if isinstance(record, dict) else None
    if isinstance(node, dict) and isinstance(node.get("per_seed"), list) and rest:
        return [resolve(r, rest) for r in node["per_seed"]]
    whole = resolve(record, path)
    return whole["per_seed"] if isinstance(whole, dict) and "per_seed" in whole else None


def verdict_errors(row_key: str, verdict: str, data: dict[str, object]) -> list[str]:
    """A "met" / "not met" cell against the targets of the row's record."""
    targets = [t for node in data.values() for r in records(node, row_key) if isinstance(r, dict)
               for t in r.get("targets", [])]
    if not targets:
        return []  # the files give no targets for this row (a benchmark's): the verdict is not checked
    ok = []
    for t in targets:
        for node in data.values():
            rows = [r for r in records(node, row_key) if resolve(r, t["field"]) is not None]
            if not rows:
                continue
            value, seeds = resolve(rows[0], t["field"]), per_seed(rows[0], t["field"])
            if seeds is not None and ("min" in t or "max" in t):  # several seeds: the documented rule
                ok.append(intervals.met(seeds, t))
            elif "min" in t:
                ok.append(value >= t["min"])
            elif "max" in t:
                ok.append(value <= t["max"])
            else:
                other = [r for r in records(node, t["above_stage"]) if resolve(r, t["field"]) is not None]
                ok.append(bool(other) and value > resolve(other[0], t["field"]))
            break
        else:
            return [f"row {row_key!r}: no named file has {t['field']} for it"]
    expected = "met" if all(ok) else "not met"
    return [] if verdict == expected else [f"row {row_key!r} says {verdict!r}, its files say {expected!r}"]


def check(t: Table) -> list[str]:
    """What is wrong with one table (nothing if every number is its files')."""
    where = f"{t.page.relative_to(ROOT)}:{t.line}"
    shows_numbers = any(numbers(c) for r in t.rows for c in r)
    if not t.files:
        return [f"{where}: a table with numbers names no result file (<!-- results: ... -->)"] if shows_numbers else []
    errors = [f"{where}: {p} is not a file" for p in t.files if not (ROOT / p).is_file()]
    if errors:
        return errors
    if not all(p.endswith((".yaml", ".yml")) for p in t.files) and "python " not in "".join(
            CODE_SPAN.findall(t.section)):
        errors.append(f"{where}: the text before the table does not name the command that made {t.files}")
    data = {p: load(p) for p in t.files}
    skip = {i for i, h in enumerate(t.header) if h in t.unchecked}
    keys = [row[0].replace("**", "").strip() for row in t.rows]
    # A file with a record for some row of the table speaks for those rows only; one with none, for all.
    keyed = {p: any(records(node, k) for k in keys) for p, node in data.items()}
    for key, row in zip(keys, t.rows, strict=True):
        scoped = {p: [x for r in records(node, key) for x in leaves(r)] if keyed[p] else leaves(node)
                  for p, node in data.items()}
        pool = [x for v in scoped.values() for x in v]
        for i, c in enumerate(row):
            if i in skip:
                continue
            for shown in numbers(c):
                if not found_in(shown, pool):
                    errors.append(f"{where}: row {key!r}, column {t.header[i] if i < len(t.header) else i!r}: "
                                  f"{shown.text} is not in {', '.join(t.files)}")
            plain = c.replace("*", "").strip()
            if plain in ("met", "not met"):
                errors.extend(f"{where}: {e}" for e in verdict_errors(key, plain, data))
    return errors


# ---------------------------------------------------------------------------------------------- tests


def _tracked() -> set[str] | None:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None  # not a git checkout (an unpacked sdist): existence is checked, not commits
    return set(out.splitlines())


def test_every_results_table_shows_the_numbers_of_committed_files():
    all_tables = [t for page in PAGES for t in tables(page.read_text(), page)]
    assert sum(bool(t.files) for t in all_tables) >= 5
    errors = [e for t in all_tables for e in check(t)]
    tracked = _tracked()
    if tracked is not None:
        errors += [f"{t.page.relative_to(ROOT)}:{t.line}: {p} is not committed"
                   for t in all_tables for p in t.files if p not in tracked]
    assert not errors, "\n".join(errors)


README_TABLE = "docs/results/stageall-seed0-capture/results.json docs/results/targets.json"


def _readme_results_table() -> str:
    """The Results page's table of the default run against the paper, with its line and the command that
    made it."""
    text = (ROOT / "docs" / "results.md").read_text()
    start = text.index(f"<!-- results: {README_TABLE} -->")
    return "`python -m jaxpursuit.train stage=all`\n\n" + text[start:text.index("\n\n", start)]


@pytest.mark.parametrize(("old", "new"), [("96.2%", "96.3%"),  # another number
                                          ("| 93% | 7% |", "| 94% | 7% |"),  # another stage's number
                                          ("| met |", "| **not met** |")])  # a wrong verdict
def test_the_check_fails_when_a_number_of_the_readme_table_changes(old, new):
    block = _readme_results_table()
    assert not [e for t in tables(block) for e in check(t)]
    changed = block.replace(old, new, 1)
    assert changed != block
    assert [e for t in tables(changed) for e in check(t)]
    bare = block.replace(f"<!-- results: {README_TABLE} -->\n", "")
    assert tables(bare)[0].files == [] and check(tables(bare)[0])  # without its line: no file, an error


def _table_script():
    from jaxpursuit.report import paper_table

    return paper_table


def _generated_blocks(text: str) -> list[tuple[str, str]]:
    """(the block as the page shows it, as python -m jaxpursuit.report table prints it) for every table of the kinds
    the script makes: the stage table against the paper and a run's summary row."""
    table = _table_script()
    out = []
    for m in re.finditer(r"<!-- results: (\S+)([^>]*)-->\n(\| [^\n]*)\n(?:\|[^\n]*\n?)*", text):
        if m.group(3) in (table.STAGE_HEADER, table.SUMMARY_HEADER, table.TABLE4_HEADER):
            out.append((m.group(0).rstrip("\n"), table.generate(ROOT / m.group(1), m.group(3))))
        elif m.group(3) == table.PROTOCOLS_HEADER:  # its line names both protocols' seeds.json
            second = m.group(2).split()[0]
            out.append((m.group(0).rstrip("\n"), table.protocols_table(ROOT / Path(m.group(1)).parent,
                                                                        ROOT / Path(second).parent)))
    return out


def test_every_stage_and_summary_table_is_exactly_what_its_file_gives():
    """Cell by cell, so that a number in the wrong column (A's and B's collisions swapped, p1 for P1, one
    program's count for another's) fails too, not only a number absent from the file."""
    blocks = [(page, b) for page in PAGES for b in _generated_blocks(page.read_text())]
    assert len(blocks) >= 4
    wrong = [f"{page.relative_to(ROOT)}: {shown.splitlines()[0]}\nshown:\n{shown}\nthe file gives:\n{made}"
             for page, (shown, made) in blocks if shown != made]
    assert not wrong, "\n\n".join(wrong)
    shown, made = blocks[0][1]
    lines = shown.splitlines()
    cells = lines[3].split("|")  # stage I's row: A's and B's collisions swapped (both numbers stay in the file)
    assert cells[6] != cells[7], "pick a row whose two collision rates differ"
    cells[6], cells[7] = cells[7], cells[6]
    swapped = "\n".join([*lines[:3], "|".join(cells), *lines[4:]])
    assert swapped != shown and swapped != made
    assert not [e for t in tables("`python -m jaxpursuit.train stage=all`\n\n" + swapped) for e in check(t)]


def test_the_table_script_prints_a_table_the_check_accepts():
    table = _table_script()
    printed = table.table(ROOT / "docs" / "results" / "stageall-seed0-capture" / "results.json")
    assert not [e for t in tables("`python -m jaxpursuit.train stage=all`\n\n" + printed) for e in check(t)]
    assert printed in (ROOT / "docs" / "results.md").read_text()


def test_the_results_copy_is_the_shipped_policy_s_record():
    copy = json.loads((ROOT / "docs" / "results" / "stageall-seed0.json").read_text())
    shipped = ROOT / "jaxpursuit" / "policies" / "stageall-seed0" / "policy.json"
    if shipped.exists():
        assert copy["stages"] == json.loads(shipped.read_text())["stages"]
    assert copy["command"] == "python -m jaxpursuit.train stage=all"


def build_site(root: Path, site: Path) -> subprocess.CompletedProcess:
    """mkdocs build --strict of the site under `root`, without -q: -q would hide the warnings that
    --strict turns into a failure."""
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(root / "mkdocs.yml"),
                           "-d", str(site)], capture_output=True, text=True, cwd=root)


def test_site_builds_strict(tmp_path):
    """mkdocs --strict: a broken link, a missing picture, an anchor that is not there or a page left out
    of the nav fails. The same build of a copy with one anchor broken on purpose fails, naming it."""
    out = build_site(ROOT, tmp_path / "site")
    assert out.returncode == 0, out.stderr[-4000:]
    assert (tmp_path / "site" / "index.html").exists()
    broken = tmp_path / "broken"
    shutil.copytree(ROOT / "docs", broken / "docs")
    shutil.copy(ROOT / "mkdocs.yml", broken / "mkdocs.yml")
    with open(broken / "docs" / "index.md", "a") as f:
        f.write("\nSee [nowhere](results.md#no-such-anchor).\n")
    out = build_site(broken, tmp_path / "broken-site")
    assert out.returncode != 0 and "no-such-anchor" in out.stderr, out.stderr[-4000:]


def _prose(text: str) -> str:
    """A page without its fenced code blocks and HTML comments."""
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced:
            out.append(line)
    return re.sub(r"<!--.*?-->", "", "\n".join(out), flags=re.S)


def test_readme_links_and_pictures_resolve_and_its_commands_are_what_ci_runs():
    text = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", _prose(text))
    assert targets
    missing = [t for t in targets if "://" not in t and not (ROOT / t).exists()]
    assert not missing, missing
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert ci[-1] == "pytest" and re.search(r"^pytest\b", text, re.M)
    install = next(line for line in ci if line.startswith("pip install")).replace(" --quiet", "")
    assert install == 'pip install -e ".[dev]"' and re.search(r"^pip install -e \".\[dev\]\"$", text, re.M)


def test_docs_speak_of_the_software_not_its_history():
    bad = re.compile(r"(?<![\w&/#])#\d+\b|\bthis session\b|\bearlier runs?\b|\bissue \d+|\bis done\b", re.I)
    found = [f"{p.relative_to(ROOT)}: {m.group(0)!r}" for p in PAGES for m in bad.finditer(_prose(p.read_text()))]
    assert not found, found


def _module_file(dotted: str) -> Path | None:
    base = ROOT.joinpath(*dotted.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _top_level_names(path: Path) -> set[str]:
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
    return names


PATH_NAME = r"\b((?:jaxpursuit|bench|tests|examples|notebooks|configs|docs)(?:/[a-z0-9_.][\w.-]*)+)(?![\w*<])"


def test_docs_name_modules_and_public_names_that_exist():
    """Every `jaxpursuit.x.y`, `jaxpursuit/x.py`, `python -m bench.x` the docs name exists, and no private
    name of a module (`module._name`) is shown as something to use."""
    errors = []
    for page in PAGES:
        spans = " ".join(CODE_SPAN.findall(page.read_text())) + " " + page.read_text()
        for path in set(re.findall(PATH_NAME, spans)):
            if not (ROOT / path).exists():
                errors.append(f"{page.relative_to(ROOT)}: {path} does not exist")
        for dotted in set(re.findall(r"\b((?:jaxpursuit|bench)(?:\.\w+)+)", spans)):
            parts = dotted.split(".")
            for cut in range(len(parts), 0, -1):
                module = _module_file(".".join(parts[:cut]))
                if module is not None:
                    break
            rest = parts[cut:]
            if module is None or (rest and rest[0] not in _top_level_names(module) and not (
                    module.name == "__init__.py" and _module_file(".".join(parts[:cut + 1])))):
                errors.append(f"{page.relative_to(ROOT)}: {dotted} does not exist")
        for private in set(re.findall(r"\b[a-z]\w*\._[a-z]\w*", _prose(page.read_text()))):
            errors.append(f"{page.relative_to(ROOT)}: private name {private}")
    assert not errors, "\n".join(sorted(errors))
