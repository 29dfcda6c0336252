"""The truth rule: services never read the simulator's engine or its ground truth.

Only the sim publishes ``<ns>/sim/truth/**``; only the evaluation harness (``eval/``) and the
tests may read it or drive the sim in-process. The rule is checked on the syntax tree of every
module under ``services/`` except ``services/sim`` (the sim owns its truth). Nothing else under
``services/`` is allowlisted. A module breaks the rule when it

- imports the sim: ``import services.sim[.x]``, ``from services.sim[.x] import y``,
  ``from services import sim``, a relative ``from ..sim import world``, or names the module in a
  string (``importlib.import_module("services.sim.world")``, ``__import__``);
- names a truth key: the ``sim_truth`` key builder (attribute or name), or a string whose
  ``/``-separated parts include ``truth`` (``"sim/truth/state"``, ``keys.sim("truth")``, the
  constant parts of an f-string);
- names a truth message of ``schemas.sim`` (``Truth``, ``ObjectTruth``, ``ContactTruth``), by
  import or as an attribute (``schemas.sim.Truth``), or the pop-up box query the evaluator plays
  the world with (``SIM_SPAWN``, ``SpawnBoxRequest``, ``SpawnBoxReply``);
- calls a ``.truth()`` method (``SimWorld(...).truth()``).

``elle echo KEY`` (services/cli/main.py) is no violation: it subscribes to whatever key the user
types and decodes by the sample's encoding; it names no truth key and imports no truth message.
The user who types ``elle echo elle/sim/truth/state`` is the evaluator, not a service.

A second rule closes the back door: service modules do not import ``eval`` (which does read
truth). The command-line front ends (``services/cli/`` and the plugins ``services/<name>/cli.py``,
run in the ``elle`` process, never in a service's) may dispatch to it (``elle demo``,
``elle bench``, ``elle perception figure`` from synthetic scenes).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TRUTH_MESSAGES = {"Truth", "ObjectTruth", "ContactTruth", "SIM_SPAWN", "SpawnBoxRequest", "SpawnBoxReply"}
TRUTH_KEY = re.compile(r"(^|/)truth(/|$)")
SIM = "services.sim"


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    """The absolute module of a (possibly relative) ``from ... import``."""
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
    return ".".join(base + ([node.module] if node.module else []))


def _is_sim(name: str) -> bool:
    return name == SIM or name.startswith(SIM + ".")


def module_violations(source: str, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, what) for every breach of the truth rule in one module's source."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Import):
            found += [(line, f"import {a.name}") for a in node.names if _is_sim(a.name)]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node, is_package)
            for a in node.names:
                if _is_sim(target) or _is_sim(f"{target}.{a.name}"):
                    found.append((line, f"from {target} import {a.name}"))
                elif target.startswith("schemas") and a.name in TRUTH_MESSAGES:
                    found.append((line, f"from {target} import {a.name} (a truth message)"))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if _is_sim(node.value):
                found.append((line, f"names the module {node.value!r}"))
            elif TRUTH_KEY.search(node.value):
                found.append((line, f"a truth key string {node.value!r}"))
        elif isinstance(node, ast.Attribute):
            if node.attr == "sim_truth":
                found.append((line, "the sim_truth key"))
            elif node.attr in TRUTH_MESSAGES:
                found.append((line, f"the {node.attr} message"))
        elif isinstance(node, ast.Name) and node.id == "sim_truth":
            found.append((line, "the sim_truth key"))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "truth":
            found.append((line, "a .truth() call (the sim's ground truth)"))
    return found


def _is_cli_front_end(rel: Path) -> bool:
    return rel.parts[:2] == ("services", "cli") or (len(rel.parts) == 3 and rel.name == "cli.py")


def eval_imports(source: str) -> list[tuple[int, str]]:
    """(line, what) for every import of the ``eval`` package (absolute imports only: it is top-level)."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, f"import {a.name}") for a in node.names if a.name.split(".")[0] == "eval"]
        elif isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] == "eval":
            found.append((node.lineno, f"from {node.module} import ..."))
    return found


def violations(root: Path) -> list[str]:
    """Every breach under ``root/services`` (``root`` is the repository, or a planted copy)."""
    out: list[str] = []
    for path in sorted((root / "services").rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[:2] == ("services", "sim"):
            continue
        source = path.read_text()
        hits = module_violations(source, _module_name(root, path), path.name == "__init__.py")
        if not _is_cli_front_end(rel):
            hits += [(line, f"{what} (service code may not use the evaluation harness)") for line, what in eval_imports(source)]
        out += [f"{rel}:{line}: {what}" for line, what in sorted(hits)]
    return out


def test_no_service_reads_truth_or_imports_the_sim():
    offenders = violations(REPO)
    assert not offenders, "services must not import services.sim nor read its ground truth:\n" + "\n".join(offenders)


def test_the_services_tree_is_scanned():
    # the rule has something to look at: the service packages whose modules it parses
    scanned = {p.relative_to(REPO).parts[1] for p in (REPO / "services").rglob("*.py")} - {"sim"}
    assert {"perception", "interface", "common", "cli", "supervisor"} <= scanned


PLANTED = {
    "import": "import services.sim.world\n",
    "import_package": "import services.sim as s\n",
    "from_module": "from services.sim.world import SimWorld\n",
    "from_package": "from services import sim\n",
    "relative": "from ..sim.world import SimWorld\n",
    "relative_package": "from .. import sim\n",
    "importlib": "import importlib\nw = importlib.import_module('services.sim.world')\n",
    "dunder_import": "w = __import__('services.sim.scenario')\n",
    "key_builder": "def setup(self):\n    self.bus.subscribe(self.keys.sim_truth('state'), object)\n",
    "key_string": "KEY = 'elle/sim/truth/state'\n",
    "key_fstring": "def k(ns):\n    return f'{ns}/sim/truth/state'\n",
    "key_part": "def k(keys):\n    return keys.sim('truth')\n",
    "truth_message": "from schemas.sim import Clock, Truth\n",
    "truth_struct": "from schemas.sim import ObjectTruth\n",
    "truth_attribute": "import schemas.sim\nT = schemas.sim.Truth\n",
    "truth_call": "def peek(world):\n    return world.truth().base_pose\n",
    "eval_import": "from eval.simscan import sim_tilt_scan\n",
}


def _plant(root: Path, text: str, where: str = "services/perception/x.py") -> None:
    for pkg in ("services", "services/perception", "services/cli", "services/sim"):
        (root / pkg).mkdir(parents=True, exist_ok=True)
        (root / pkg / "__init__.py").touch()
    (root / where).write_text(text)


@pytest.mark.parametrize("form", sorted(PLANTED))
def test_the_rule_catches_a_planted_violation(tmp_path, form):
    _plant(tmp_path, PLANTED[form])
    found = violations(tmp_path)
    assert len(found) >= 1 and all(f.startswith("services/perception/x.py:") for f in found), found


def test_clean_modules_and_the_sim_itself_pass(tmp_path):
    _plant(tmp_path, "from services.common.bus import Latest\nfrom schemas.sim import Clock\n"
                     "def f(keys):\n    return keys.sim('clock'), 'a truthful comment'\n")
    (tmp_path / "services/sim/world.py").write_text("from services.sim.model import M\nT = 'sim/truth/state'\n")
    (tmp_path / "services/cli/main.py").write_text("from eval import demo\n")
    assert violations(tmp_path) == []


def test_the_cli_front_end_still_may_not_import_the_sim(tmp_path):
    _plant(tmp_path, "from services.sim.world import SimWorld\n", where="services/cli/main.py")
    assert violations(tmp_path) == ["services/cli/main.py:1: from services.sim.world import SimWorld"]
