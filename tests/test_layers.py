"""The house's layers hold: no module imports one of a higher layer, lazy imports inside
functions included (``cli`` > ``campaign``/``tuner``/``control``/``catalogue`` >
``identification``/``scenarios``/``export`` > ``case`` > ``simulation`` > ``solvers`` >
``physics``, with ``model`` and ``measurements`` beside them and the root's single modules at the
ground, the executable `mastsway/__main__.py` on top)."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mastsway"
#: a package's layer; a module may import its own layer and those below it
LAYER = {"physics": 1, "model": 1, "measurements": 1, "solvers": 2, "simulation": 3, "case": 4,
         "identification": 5, "scenarios": 5, "export": 5,
         "campaign": 6, "tuner": 6, "control": 6, "catalogue": 6, "cli": 7, "__main__": 8}
GROUND = 0      #: the single modules at the package root (errors, outputs, trace, ...)


def layer_of(module: str) -> int:
    parts = module.split(".")
    return LAYER.get(parts[1], GROUND) if len(parts) > 1 else GROUND


def imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mastsway.") \
                and node.level == 0:
            yield node.module, node.lineno
        elif isinstance(node, ast.Import):
            yield from ((a.name, node.lineno) for a in node.names if a.name.startswith("mastsway."))


def upward_imports() -> list[str]:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        for target, line in imports(path):
            if layer_of(target) > layer_of(module):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {module} imports {target}")
    return found


def test_no_module_imports_a_higher_layer():
    assert upward_imports() == []


def test_the_check_sees_an_upward_import(tmp_path, monkeypatch):
    """Break it on purpose: a physics module importing the CLI is found."""
    fake = tmp_path / "mastsway" / "physics"
    fake.mkdir(parents=True)
    (fake / "bad.py").write_text("def f():\n    from mastsway.cli import main\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", tmp_path / "mastsway")
    assert upward_imports() == ["mastsway/physics/bad.py:2: mastsway.physics.bad imports mastsway.cli"]


@pytest.mark.parametrize("module, layer", [("mastsway.errors", GROUND), ("mastsway.physics.kernel", 1),
                                           ("mastsway.cli.sim_cmds", 7), ("mastsway.case.case", 4)])
def test_layers_of_known_modules(module, layer):
    assert layer_of(module) == layer
