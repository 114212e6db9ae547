"""The import layering stated in the README: base <- stages <- applications, and no import circle anywhere.

Read from the source (every import, including those inside functions), so a lazy import cannot hide a circle.
"""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("motiongen", "tokenizer_vqvae", "rewards", "tracker", "eval")
# The layers are folders: motiongen/core/ (base), the stage packages, motiongen/apps/ (and grpo_finetune.py).
BASE_PACKAGE, APPS_PACKAGE = "motiongen.core", "motiongen.apps"
BASE_EXTRA = {"motiongen", "motiongen.data.schema"}  # the package's own __init__ (environment defaults), the schema
APPS_EXTRA = {"grpo_finetune"}


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for f in (REPO / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(REPO).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = f
    mods["grpo_finetune"] = REPO / "grpo_finetune.py"
    return mods


def _graph() -> dict[str, set[str]]:
    mods = _modules()

    def resolve(name):
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [f"{node.module}.{a.name}" for a in node.names]
            for n in names:
                t = resolve(n)
                if t and t != m:
                    edges[m].add(t)
    return edges


def _in(m: str, package: str) -> bool:
    return m == package or m.startswith(package + ".")


def _layer(m: str) -> int:
    if m in BASE_EXTRA or _in(m, BASE_PACKAGE):
        return 0
    if m in APPS_EXTRA or _in(m, APPS_PACKAGE) or m.startswith("eval"):
        return 2
    return 1


def test_no_import_circles():
    edges = _graph()
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(v):
        state[v] = 1
        path.append(v)
        for w in sorted(edges[v]):
            if state.get(w) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(w):] + [w]))
            if w not in state:
                visit(w)
        path.pop()
        state[v] = 2

    for v in sorted(edges):
        if v not in state:
            visit(v)


def test_no_import_from_a_higher_layer():
    edges = _graph()
    up = sorted(f"{m} -> {t}" for m, ts in edges.items() for t in ts if _layer(t) > _layer(m))
    assert not up, "imports from a higher layer: " + "; ".join(up)
    # the base layer is really there, and really the base
    mods = set(edges)
    base = {m for m in mods if _in(m, BASE_PACKAGE)}
    apps = {m for m in mods if _in(m, APPS_PACKAGE)}
    assert {"motiongen.core.skeleton", "motiongen.core.io", "motiongen.core.training"} <= base
    assert {"motiongen.apps.cli", "motiongen.apps.generate", "motiongen.apps.simulate",
            "motiongen.apps.references"} <= apps and BASE_EXTRA | APPS_EXTRA <= mods
    assert edges["motiongen.core.skeleton"] <= {"motiongen.core.errors"}


def test_layers_are_folders():
    """Inside motiongen/ only packages: the base (core/), the stages (data/, lm/, grpo/) and the applications
    (apps/); no module sits beside them."""
    top = REPO / "motiongen"
    assert sorted(p.name for p in top.glob("*.py")) == ["__init__.py"]
    assert {"core", "apps", "data", "lm", "grpo"} <= {p.name for p in top.iterdir() if (p / "__init__.py").is_file()}
