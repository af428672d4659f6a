"""The package's layering: no import cycles between its subpackages and modules, counting the
imports inside functions (only ``if TYPE_CHECKING:`` blocks are left out)."""

import ast
import re
from pathlib import Path

import failsafe_nav

PACKAGE = Path(failsafe_nav.__file__).parent


def unit(module: str) -> str:
    """A subpackage (``failsafe_nav.localisation``) or a top-level module (``failsafe_nav.train``)."""
    return ".".join(module.split(".")[:2])


def imports(path: Path):
    tree = ast.parse(path.read_text())
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(id(child) for child in ast.walk(node))
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("failsafe_nav"):
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names if alias.name.startswith("failsafe_nav"))


def dependency_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        module = ".".join(("failsafe_nav", *path.relative_to(PACKAGE).with_suffix("").parts))
        source = unit(module)
        for target in imports(path):
            if unit(target) not in (source, "failsafe_nav"):
                graph.setdefault(source, set()).add(unit(target))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                found.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_import_cycles_between_subpackages_or_modules():
    assert cycles(dependency_graph()) == []


def test_the_cycle_finder_finds_one():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]


# tooling that drives the references and scenes on purpose: the benchmarks, the estimator and
# long-run tables, and their top-level command shims
TOOLING = {"failsafe_nav.tools", "failsafe_nav.bench", "failsafe_nav.estimators"}


def test_the_runtime_never_imports_the_testing_subpackage():
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        module = ".".join(("failsafe_nav", *path.relative_to(PACKAGE).with_suffix("").parts))
        if unit(module) == "failsafe_nav.testing" or unit(module) in TOOLING:
            continue
        offenders += [f"{module} -> {target}" for target in imports(path) if unit(target) == "failsafe_nav.testing"]
    assert offenders == []


def module_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (a package's ``__init__`` counts as the package)."""
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        modules[".".join(("failsafe_nav", *parts))] = path
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        for target in imports(path):
            if target in modules and target != module and not module.startswith(target + "."):
                graph.setdefault(module, set()).add(target)  # a package's parents run first: not an edge
    return graph


def test_no_import_cycles_between_modules_inside_subpackages_either():
    assert cycles(module_graph()) == []


def test_the_readmes_layout_paragraph_names_every_room():
    import re

    readme = (PACKAGE.parent / "README.md").read_text()
    paragraph = readme[readme.index("Package layout (`failsafe_nav/`)") :].split("\n\n")[0]
    named = set(re.findall(r"`([a-z_]+/|[a-z_]+\.py)`", paragraph)) - {"failsafe_nav/", "maps/"}
    rooms = {p.name + "/" for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    rooms |= {"conf/"} | {p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
    assert named == rooms


def test_one_training_start_up_resolves_each_component_class_once(tmp_path, monkeypatch):
    """Validation, the memory check, the env chains and the agent share one resolution of each
    ``_target_`` (the agent's, the localiser's, the reward's, the map's and its components'), however
    many envs the run builds."""
    import importlib
    from collections import Counter

    import hydra._internal.utils as hydra_internal
    import hydra.utils

    from failsafe_nav import load_config
    from failsafe_nav.training.trainer import Trainer
    from tests.helpers import quiet_overrides

    importlib.import_module("failsafe_nav.arguments").resolve_class.cache_clear()
    counts = Counter()
    locate, get_class = hydra_internal._locate, hydra.utils.get_class

    def counting_locate(path):
        counts[path] += 1
        return locate(path)

    def counting_get_class(path):
        counts[path] += 1
        return get_class(path)

    monkeypatch.setattr(hydra_internal, "_locate", counting_locate)
    monkeypatch.setattr(hydra.utils, "get_class", counting_get_class)
    cfg = load_config(quiet_overrides(tmp_path, "localiser=ekf_slam", "reward=belief", "recorder=none"))
    Trainer(cfg, tmp_path).lock.release()  # two env chains, the agent, the memory check
    map_targets = [cfg.map._target_, *(c._target_ for c in cfg.map.components.values())]
    assert len(map_targets) == 5  # the default mixed map and its four generators
    for target in (cfg.agent._target_, cfg.localiser._target_, cfg.reward._target_, *map_targets):
        assert counts[target] == 1, (target, counts[target])


def code_without_docstrings(path: Path) -> str:
    """A module's code as Python reads it: docstrings and comments left out."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            if isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return ast.unparse(tree)


def test_the_agents_hold_no_teacher_code():
    """The teacher is a loss term (training/teacher.py): an agent offers its RL loss and its actor's
    scores, and no agent module names a teacher or ADVISOR outside its docstrings."""
    offenders = [
        path.name
        for path in sorted((PACKAGE / "agents").glob("*.py"))
        if re.search("teacher|advisor", code_without_docstrings(path), re.IGNORECASE)
    ]
    assert offenders == []
    assert re.search("teacher", code_without_docstrings(PACKAGE / "training" / "teacher.py"))  # the check reads code


def imports_inside_functions() -> list[tuple[Path, int]]:
    """(module, line) of each import of the package's own modules inside a function."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for function in ast.walk(ast.parse(path.read_text())):
            if isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(function):
                    own = isinstance(node, ast.ImportFrom) and (node.module or "").startswith("failsafe_nav")
                    own |= isinstance(node, ast.Import) and any(a.name.startswith("failsafe_nav") for a in node.names)
                    if own and (path, node.lineno) not in found:
                        found.append((path, node.lineno))
    return found


def test_the_packages_own_imports_sit_at_the_top_but_a_few_that_say_why():
    """An import inside a function hides an arrow from the reader and from the layering tests: at
    most ten, each with its reason in a comment on its line or the lines just above (the commands'
    lazy torch, which keeps --help fast)."""
    inside = imports_inside_functions()
    assert 0 < len(inside) <= 10, inside
    for path, line in inside:
        lines = path.read_text().splitlines()
        around = [lines[line - 1], *lines[max(line - 4, 0) : line - 1]]
        assert any("#" in text for text in around), f"{path.name}:{line} says no reason"


def test_no_module_of_the_package_is_over_450_lines():
    """A room that outgrows a reader's sitting is split by concept (EKF-SLAM's algebra, association
    and filter; the particle maps; the range-bearing model both SLAM filters share)."""
    long = {
        path.relative_to(PACKAGE).as_posix(): n
        for path in PACKAGE.rglob("*.py")
        if (n := len(path.read_text().splitlines())) > 450
    }
    assert long == {}
