"""The package's boundaries, read from its source: which layer imports which, and who reads
whose private members."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "cosearch"
LAYERS = ("envs", "agents", "integrations")  # above the core, in this order

# The core's friend calls: Belief's and the examination maps' unchecked fast paths, which
# the two searches (search.py, events.py) call on their own beliefs and maps after checking
# the arguments once. Nothing outside the core reads a private member of another module.
CORE_FRIENDS = {"_trusted", "_update", "_update_three", "_others_at", "_receive", "_stale"}
# public despite the underscore: the NamedTuple API
NAMEDTUPLE_API = {"_fields", "_asdict", "_replace", "_make", "_field_defaults"}


def _layer(path: Path) -> str:
    rel = path.relative_to(ROOT)
    if rel.parts[:2] != ("src", "cosearch"):
        return "scripts"
    return rel.parts[2] if len(rel.parts) > 3 and rel.parts[2] in LAYERS else "core"


def _modules() -> list[Path]:
    return [*sorted(PACKAGE.rglob("*.py")), ROOT / "train.py", ROOT / "evaluate.py"]


def _own_names(tree: ast.AST) -> set[str]:
    """Every name a module defines or binds: its functions, classes, attributes it sets
    (``x._name = ...``), module and class variables, and the names it imports."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.alias):
            names.add(node.asname or node.name.split(".")[0])
    return names


def private_reads(path: Path, root: Path = ROOT) -> list[str]:
    """``x._name`` in ``path`` where x is not self or cls and the module does not define
    ``_name`` itself: a read of another module's private member."""
    tree = ast.parse(path.read_text())
    own = _own_names(tree)
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or not node.attr.startswith("_"):
            continue
        if node.attr.startswith("__") or node.attr in own or node.attr in NAMEDTUPLE_API:
            continue
        if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
            continue
        found.append(f"{path.relative_to(root)}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_module_reads_another_modules_private_members():
    """Outside the core no module reads a private member defined elsewhere (the vector env
    writes through the adapter's public writer, the compiled engine reads EventSearch's and
    Belief's public accessors); inside the core only the named friend calls."""
    found = []
    for path in _modules():
        reads = private_reads(path)
        if _layer(path) == "core":
            reads = [r for r in reads if r.rsplit(".", 1)[1] not in CORE_FRIENDS]
        found += reads
    assert found == [], "\n".join(found)


def test_the_scan_sees_a_private_read(tmp_path):
    """The scan itself: a read of another module's private member is found, and one of the
    module's own is not."""
    mod = tmp_path / "m.py"
    mod.write_text("def f(env):\n    return env._maps(0)\n\ndef _own():\n    pass\n\nx = y._own\n")
    assert private_reads(mod, tmp_path) == ["m.py:2: env._maps"]


def test_the_core_imports_no_layer_above_it():
    """The domain model (src/cosearch/*.py) imports neither the envs, the agents, the
    integrations nor any RL library."""
    above = tuple(f"cosearch.{layer}" for layer in LAYERS)
    banned = ("torch", "stable_baselines3", "pettingzoo", "gymnasium", "ray", "torchrl")
    found = []
    for path in _modules():
        if _layer(path) != "core":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                if name.startswith(above) or name.split(".")[0] in banned:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name}")
    assert found == [], "\n".join(found)
