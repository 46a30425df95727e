"""Every config key with its default and a one-line meaning, read from the comments of `configs/*.yaml`
(the one source of both): what `python -m jaxpursuit.train --help` prints.

A key's meaning is its own comment (with the comment lines that continue it), else the comment that heads
its group (the "Arena" comment for `env.x_min` .. `env.y_max`), and a `<name>_max` without its own takes that of
`<name>_min` before it. A stage's keys (`curriculum.stages.<name>.<key>`) take theirs from curriculum.yaml's
header, which describes each once.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from jaxpursuit.config.compose import CONFIG_DIR, default_tree, flat

# Each file's keys, and the section its keys sit under in the config ("" = the top); env.yaml's static and
# params sections are both flattened into env.*.
FILES = (("train.yaml", ""), ("sac.yaml", "sac."), ("crossq.yaml", "crossq."), ("curriculum.yaml", "curriculum."),
         ("env.yaml", "env."))
_KEY = re.compile(r"^(\s*)([A-Za-z_][\w]*):(.*)$")
_STAGE_KEY = re.compile(r"^#\s+(\w+(?:,\s*\w+)*):\s*(.*)$")  # "#   n_obstacles, obstacle_size: Table 1's ..."


@dataclass(frozen=True)
class Key:
    key: str  # dotted, as an override names it
    default: object
    meaning: str


def _comment(text: str) -> str | None:
    """The comment of a YAML value part (outside quotes), or None."""
    quote = None
    for i, ch in enumerate(text):
        if ch in "\"'" and quote in (None, ch):
            quote = None if quote else ch
        elif ch == "#" and quote is None:
            return text[i + 1:].strip()
    return None


def file_meanings(path: Path, prefix: str) -> dict[str, str]:
    """{dotted key: meaning} of one YAML file's block-mapping keys."""
    lines = path.read_text().splitlines()
    stack: list[tuple[int, str]] = []  # (indent, key) of the open mappings
    out: dict[str, str] = {}
    heading: dict[int, str] = {}  # indent -> the last standalone comment at that indent
    previous = ""
    pair = re.compile(r".*_max$")
    for n, line in enumerate(lines):
        stripped = line.strip()
        if stripped.startswith("#"):
            heading[len(line) - len(line.lstrip())] = stripped.lstrip("#").strip()
            continue
        m = _KEY.match(line)
        if not m:
            continue
        indent, key, rest = len(m.group(1)), m.group(2), m.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        parts = [k for _, k in stack] + [key]
        if prefix == "env." and parts[0] in ("static", "params"):
            parts = parts[1:]
        stack.append((indent, key))
        if not parts:
            continue
        own = meaning = _comment(rest)
        if own is not None:  # the comment lines below that continue it (starting at the same column)
            column = len(line) - len(rest) + rest.index("#")
            for nxt in lines[n + 1:]:
                if nxt.strip().startswith("#") and len(nxt) - len(nxt.lstrip()) == column:
                    meaning += " " + nxt.strip().lstrip("#").strip()
                else:
                    break
        elif heading.get(indent):  # a group's heading covers its keys that have no comment of their own
            meaning = heading[indent]
        elif pair.match(key) and previous:  # x_max after x_min: the pair's comment
            meaning = previous
        else:
            meaning = ""
        out[prefix + ".".join(parts)] = meaning
        previous = meaning
        heading = {i: h for i, h in heading.items() if i < indent or (i == indent and own is None)}
    return out


def stage_meanings(path: Path) -> dict[str, str]:
    """{a stage's key: meaning} from curriculum.yaml's header ("#   key: ..." and its continuation lines)."""
    out: dict[str, str] = {}
    current: list[str] = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        m = _STAGE_KEY.match(line)
        if m and line.startswith("#   ") and not line.startswith("#    "):
            current = [k.strip() for k in m.group(1).split(",")]
            for k in current:
                out[k] = m.group(2).strip()
        elif current and line.startswith("#    "):
            for k in current:
                out[k] += " " + line.lstrip("#").strip()
        else:
            current = []
    return out


def keys(config_dir: Path = CONFIG_DIR) -> list[Key]:
    """Every key of the defaults (a list is one key) with its default and meaning, in the files' order."""
    meanings: dict[str, str] = {}
    for name, prefix in FILES:
        meanings.update(file_meanings(config_dir / name, prefix))
    stage = stage_meanings(config_dir / "curriculum.yaml")
    out = []
    for key, default in flat(default_tree(config_dir)).items():
        parts = key.split(".")
        if meanings.get(key):
            meaning = meanings[key]
        elif parts[:2] == ["curriculum", "stages"] and len(parts) >= 4:
            env_key = "env." + ".".join(parts[4:]) if parts[3] == "env" and len(parts) > 4 else None
            meaning = (f"stage {parts[2]}'s own {env_key}: {meanings.get(env_key, '')}" if env_key
                       else stage.get(parts[3], ""))
        else:
            meaning = meanings.get(".".join(parts[:-1]), "")  # a mapping's entries (league.anchors.<name>)
        out.append(Key(key, default, " ".join(meaning.split())))
    return out


def help_text(usage: str, config_dir: Path = CONFIG_DIR) -> str:
    """`usage`, then one line per key: `key=default  meaning`."""
    rows = keys(config_dir)
    width = min(48, max(len(f"{k.key}={_shown(k.default)}") for k in rows))
    body = [f"  {f'{k.key}={_shown(k.default)}':<{width}}  {k.meaning}" for k in rows]
    return "\n".join([usage, "", "Every key=value override, with its default (configs/*.yaml):", *body])


def _shown(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return "[" + ",".join(_shown(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else "{...}"
    return str(value)
