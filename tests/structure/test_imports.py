"""The modules of flexreshape.structure import each other without a circle, lazy imports included;
the numerical core (uncertain, analysis, synthesis) imports no application layer."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "src" / "flexreshape" / "structure"


def _edges():
    mods = {f.stem for f in ROOT.glob("*.py")} - {"__init__"}
    edges = {m: set() for m in mods}
    for m in mods:
        for node in ast.walk(ast.parse((ROOT / f"{m}.py").read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                target = (node.module or "").split(".")[0]
                if target in mods:
                    edges[m].add(target)
    return edges


def test_structure_modules_import_each_other_without_a_circle():
    edges = _edges()
    state = {}

    def visit(m, path):
        state[m] = "open"
        for t in sorted(edges[m]):
            assert state.get(t) != "open", "import circle: " + " -> ".join(path + [t])
            if t not in state:
                visit(t, path + [t])
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    # the grey-box pieces that used to import each other
    assert "greybox" not in edges["sensitivity"]
    assert "sensitivity" in edges["greybox_calibration"]


PACKAGE = ROOT.parent
CORE = ("uncertain", "analysis", "synthesis")
# what the numerical core may use besides itself: the errors and the thread/process helpers
CORE_MAY_USE = set(CORE) | {"errors", "threads", "parallel"}


def _flexreshape_imports(path, package=PACKAGE):
    """The flexreshape top-level modules a file of ``package`` imports (absolute or relative, lazy
    ones too)."""
    rel = path.relative_to(package).with_suffix("").parts  # e.g. ("analysis", "mu")
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(rel[: len(rel) - node.level])
                parts = base + (node.module.split(".") if node.module else [])
                names = [parts] if parts else [[a.name] for a in node.names]
            elif (node.module or "").split(".")[0] == "flexreshape":
                parts = node.module.split(".")[1:]
                names = [parts] if parts else [[a.name] for a in node.names]
            else:
                continue
            found |= {n[0] for n in names if n}
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names
                      if a.name.startswith("flexreshape.") and a.name.count(".") >= 1}
    return found


def test_the_numerical_core_imports_no_application_layer():
    bad = {}
    for pkg in CORE:
        for f in sorted((PACKAGE / pkg).glob("*.py")):
            extra = _flexreshape_imports(f) - CORE_MAY_USE
            if extra:
                bad[f"{pkg}/{f.name}"] = sorted(extra)
    assert not bad, f"the numerical core imports application layers: {bad}"


def test_the_import_scan_sees_an_application_import(tmp_path):
    # the scan above must be able to fail: a relative and an absolute import of a figure module
    d = tmp_path / "flexreshape"
    (d / "analysis").mkdir(parents=True)
    f = d / "analysis" / "x.py"
    f.write_text("from ..figure_files import save_figure\n\ndef g():\n    import flexreshape.design.figures\n")
    assert _flexreshape_imports(f, d) == {"figure_files", "design"}
