"""The repository's layout holds: the core needs no Blender, and the product (``gi_layers/``)
never reaches for the development tools (``gilayers_dev/``), which stay out of the zip
(``tests/test_extension.py``)."""

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

IMPORT_ALL_OF_THE_CORE = textwrap.dedent("""
    import importlib
    import pkgutil
    import sys

    sys.path.insert(0, sys.argv[1])
    import gi_layers.core

    def blender():
        return sorted({m.split(".")[0] for m in sys.modules if m.startswith(("bpy", "_bpy", "mathutils"))})

    names = [m.name for m in pkgutil.walk_packages(gi_layers.core.__path__, "gi_layers.core.")]
    for name in names:
        importlib.import_module(name)
        assert not blender(), f"importing {name} imported {', '.join(blender())}"
    print(len(names))
    assert "bpy" not in sys.modules
""")


def test_importing_every_core_module_imports_no_bpy():
    # A fresh interpreter (this one has bpy loaded by other tests), the test
    # environment's Python: every module under gi_layers/core, found by walking it.
    run = subprocess.run([sys.executable, "-c", IMPORT_ALL_OF_THE_CORE, str(ROOT)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    expected = [p for p in (ROOT / "gi_layers" / "core").rglob("*.py") if "__pycache__" not in p.parts]
    assert int(run.stdout.split()[-1]) == len(expected) - 1  # every module but gi_layers/core/__init__.py itself


def _imported(path: Path) -> set[str]:
    """The absolute names of the modules a file imports (relative imports resolved)."""
    package = path.relative_to(ROOT).with_suffix("").parts[:-1]
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else ()
            names.add(".".join([*base, *([node.module] if node.module else [])]))
    return names


def test_the_product_never_imports_the_development_tools():
    offenders = {str(p.relative_to(ROOT)): sorted(n for n in _imported(p) if n.split(".")[0] == "gilayers_dev")
                 for p in (ROOT / "gi_layers").rglob("*.py") if "__pycache__" not in p.parts}
    assert not {k: v for k, v in offenders.items() if v}
    # The dev package is found by absolute name from the repository: it imports the product as `gi_layers`.
    assert "gi_layers.core.output_files" in _imported(ROOT / "gilayers_dev" / "figures.py")
