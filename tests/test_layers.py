"""The package's layering, read from the source (no project code runs): every import of a package module
(function-local ones too) points to its own layer or one below, the env never imports the learner,
no import circle, no private name used outside its module, and no module with a `main()` (a CLI) is
imported by another module of the package or of bench/."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Bottom to top (docs/architecture.md); a module belongs to the first layer with a prefix of its name.
LAYERS = (
    ("core", ("jaxpursuit.env", "jaxpursuit.agents", "jaxpursuit.baselines", "jaxpursuit.loop")),
    ("metrics", ("jaxpursuit.metrics",)),
    ("config", ("jaxpursuit.config",)),
    ("experiment", ("jaxpursuit.experiment",)),
    ("runs", ("jaxpursuit.runs",)),
    ("report", ("jaxpursuit.report",)),
    ("jobs", ("jaxpursuit.jobs", "jaxpursuit.wrappers")),
    ("cli", ("jaxpursuit.train", "jaxpursuit.evaluate", "jaxpursuit.export", "jaxpursuit.policy",
             "jaxpursuit.plotting", "jaxpursuit.report.__main__")),
)
ROOT_MODULES = 8  # at most: the five CLIs, __init__ and two more (metrics.py)


def modules(top: str = "jaxpursuit") -> dict[str, Path]:
    out = {}
    for path in sorted((ROOT / top).rglob("*.py")):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = path
    return out


PACKAGE, BENCH = modules(), modules("bench")
ALL = {**PACKAGE, **BENCH}


def layer(module: str) -> int | None:
    """The layer of the longest prefix of `module` in LAYERS (`jaxpursuit.report.__main__` is a CLI)."""
    found = [(len(p), i) for i, (_, prefixes) in enumerate(LAYERS) for p in prefixes
             if module == p or module.startswith(p + ".")]
    return max(found)[1] if found else None


def known(name: str) -> str | None:
    """The longest prefix of a dotted name that is a module of the package or of bench/."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in ALL:
            return ".".join(parts[:i])
    return None


def imports(module: str, source: str | None = None) -> tuple[set[str], list[str]]:
    """(the package and bench modules `module` imports, its uses of other modules' private names), from
    its file or from `source`."""
    path = ALL.get(module, Path(module.replace(".", "/") + ".py"))
    tree = ast.parse(path.read_text() if source is None else source, str(path))
    here = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    targets, private, aliases = set(), [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if (t := known(a.name)) and t != module:
                    targets.add(t)
                    aliases[a.asname or a.name] = a.name if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = here.split(".")[: len(here.split(".")) - node.level + 1] if node.level else []
            src = ".".join([*base, node.module] if node.module else base)
            for a in node.names:
                full = f"{src}.{a.name}"
                t = full if full in ALL else known(src)
                if t and t != module:
                    targets.add(t)
                    if full in ALL:
                        aliases[a.asname or a.name] = full
                    elif a.name.startswith("_") and not a.name.startswith("__"):
                        private.append(f"from {src} import {a.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            if node.attr.startswith("_") and not node.attr.startswith("__"):
                private.append(f"{node.value.id}.{node.attr}")
    return targets, private


GRAPH = {m: imports(m) for m in ALL}


def test_every_package_module_has_a_layer():
    assert [m for m in PACKAGE if m != "jaxpursuit" and layer(m) is None] == []


def test_the_folders_are_the_layers():
    """The package root holds the CLIs and few more modules; every folder lies in one layer, so that a
    module's path tells its layer."""
    root = sorted(p.stem for p in (ROOT / "jaxpursuit").glob("*.py"))
    assert len(root) <= ROOT_MODULES, root
    assert set(root) - {"__init__"} <= {m.split(".")[1] for m in PACKAGE if m.count(".") == 1}
    for folder in sorted(p for p in (ROOT / "jaxpursuit").iterdir() if (p / "__init__.py").exists()):
        inside = {layer(m) for m in PACKAGE
                  if m.startswith(f"jaxpursuit.{folder.name}.") and not m.endswith(".__main__")}
        assert len(inside | {layer(f"jaxpursuit.{folder.name}")}) == 1, folder.name


@pytest.mark.parametrize("module", sorted(PACKAGE))
def test_imports_point_down(module):
    if module == "jaxpursuit":
        return
    up = [t for t in GRAPH[module][0] if t in PACKAGE and t != "jaxpursuit" and layer(t) > layer(module)]
    assert up == [], f"{module} ({LAYERS[layer(module)][0]}) imports a layer above it: {sorted(up)}"


def test_the_env_never_imports_the_learner_or_the_host_side():
    for module in PACKAGE:
        if module.startswith("jaxpursuit.env"):
            outside = [t for t in GRAPH[module][0] if not t.startswith("jaxpursuit.env")]
            assert outside == [], (module, outside)


def test_no_import_circle():
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in sorted(GRAPH[m][0]):
            if state.get(t) == 1:
                pytest.fail("import circle: " + " -> ".join([*path[path.index(t):], t]))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(ALL):
        if m not in state:
            visit(m)


def test_no_private_name_crosses_modules():
    assert {m: GRAPH[m][1] for m in ALL if GRAPH[m][1]} == {}


def test_no_cli_is_imported():
    clis = {m for m, path in PACKAGE.items()
            if any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in ast.parse(path.read_text()).body)}
    assert clis == set(LAYERS[-1][1])  # the CLIs are exactly the top layer
    importers = {m: sorted(GRAPH[m][0] & clis) for m in ALL if GRAPH[m][0] & clis}
    assert importers == {}


def test_the_checker_sees_a_violation():
    """The checker itself can fail: a made-up module of the core importing the training job and using a
    private name of another module is caught on both counts."""
    probe = "jaxpursuit.env.probe"
    targets, private = imports(probe, "from jaxpursuit.jobs import host_loop\nfrom jaxpursuit.env import hashrng\n"
                                      "from jaxpursuit.metrics import _hidden\nhashrng._x\n")
    assert "jaxpursuit.jobs.host_loop" in targets and layer("jaxpursuit.jobs.host_loop") > layer(probe)
    assert sorted(private) == ["from jaxpursuit.metrics import _hidden", "hashrng._x"]


# The whole typed config (`config.Config`) is taken only where a job starts (the jobs, the wrappers' entry
# points and the CLIs), by the config layer that makes it, and by the experiment's two builders of a run
# (`Setup.create`, `check_resources`); every other function takes its own section (the env's, SAC's, the
# league's, the loggers' `train`, ...).
TAKE_THE_WHOLE_CONFIG = ("config", "jobs", "cli")
BUILDERS = {"jaxpursuit.experiment.setup": {"create"}, "jaxpursuit.experiment.resources": {"check_resources"}}


def whole_config_takers(source: str) -> set[str]:
    """The functions of `source` with a parameter annotated as the whole config (`Config`, `config.Config`)."""
    def whole(annotation: ast.expr | None) -> bool:
        return annotation is not None and ast.unparse(annotation).split(".")[-1] == "Config"

    return {node.name for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and any(whole(a.annotation) for a in [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs])}


def test_below_the_jobs_each_layer_takes_its_own_section_of_the_config():
    found = {m: whole_config_takers(path.read_text()) - BUILDERS.get(m, set()) for m, path in PACKAGE.items()
             if layer(m) is not None and LAYERS[layer(m)][0] not in TAKE_THE_WHOLE_CONFIG}
    assert {m: sorted(f) for m, f in found.items() if f} == {}
    assert whole_config_takers("def f(cfg: config.Config, env: EnvConfig): ...\ndef g(train: TrainConfig): ...") \
        == {"f"}  # the checker sees a taker


def test_omegaconf_stays_inside_the_config_layer():
    """What leaves config.load is frozen dataclasses: no module outside the config layer imports OmegaConf."""
    def imports_omegaconf(path: Path) -> bool:
        return any(isinstance(n, ast.Import) and any(a.name.split(".")[0] == "omegaconf" for a in n.names)
                   or isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "omegaconf"
                   for n in ast.walk(ast.parse(path.read_text())))

    outside = [m for m in PACKAGE if layer(m) is None or LAYERS[layer(m)][0] != "config"]
    assert sorted(m for m in outside if imports_omegaconf(PACKAGE[m])) == []
