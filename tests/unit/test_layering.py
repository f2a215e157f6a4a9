"""The package's layers, read from the import statements of every module (module-level and
inside functions): neither engine imports the other; the engine-neutral physics imports neither;
the simulation layer imports an engine only where the scene picks it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "morphofold"
ENGINES = ("morphofold.bespoke", "morphofold.fenicsx")
#: modules and packages that both engines build on: they import neither engine
ENGINE_NEUTRAL = ("contact", "physics", "constraints.py", "problem.py", "convergence.py", "engine.py")
#: the one function of the simulation layer that imports an engine (by [solver] engine)
ENGINE_PICKER = ("simulation/setup.py", "engine_for")
#: the one function of the sensitivity layer that imports an engine (its adjoint backend)
SENSITIVITY_PICKER = ("sensitivity/engines.py", "sensitivity_backend")


def _module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, root: Path = PACKAGE) -> list[tuple[str, str | None, int]]:
    """(imported module, enclosing function or None, line) for every import in ``path``;
    relative imports resolved against the module's package."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = _module_name(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found: list[tuple[str, str | None, int]] = []

    def visit(node: ast.AST, function: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, child.name if function is None else function)
                continue
            if isinstance(child, ast.Import):
                found.extend((alias.name, function, child.lineno) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = ".".join(package[: len(package) - child.level + 1])
                    module = f"{base}.{child.module}" if child.module else base
                else:
                    module = child.module or ""
                found.append((module, function, child.lineno))
                # `from morphofold import bespoke` names the engine package itself
                found.extend((f"{module}.{alias.name}", function, child.lineno) for alias in child.names)
            visit(child, function)

    visit(tree, None)
    return found


def _imports_engine(module: str, engine: str) -> bool:
    return module == engine or module.startswith(engine + ".")


def _files(*names: str) -> list[Path]:
    out: list[Path] = []
    for name in names:
        p = PACKAGE / name
        out.extend(sorted(p.rglob("*.py")) if p.is_dir() else [p])
    return out


def _violations(files: list[Path], engines: tuple[str, ...], allowed_function: str | None = None,
                root: Path = PACKAGE) -> list[str]:
    return [f"{f.relative_to(root.parent)}:{line} imports {module}"
            for f in files for module, function, line in imports(f, root)
            if any(_imports_engine(module, e) for e in engines)
            and not (allowed_function is not None and function == allowed_function)]


def test_the_import_parser_sees_module_level_function_local_and_relative_imports(tmp_path):
    pkg = tmp_path / "morphofold" / "contact"
    pkg.mkdir(parents=True)
    f = pkg / "x.py"
    f.write_text("import os\nfrom ..bespoke import engine\n\ndef f():\n    import morphofold.fenicsx.engine\n")
    root = tmp_path / "morphofold"
    found = imports(f, root)
    assert ("morphofold.bespoke", None, 2) in found and ("morphofold.bespoke.engine", None, 2) in found
    assert ("morphofold.fenicsx.engine", "f", 5) in found
    assert len(_violations([f], ENGINES, root=root)) == 3 and not _violations([f], ("morphofold.mesh",), root=root)
    assert len(_violations([f], ENGINES, allowed_function="f", root=root)) == 2


@pytest.mark.parametrize("engine, other", [("fenicsx", "morphofold.bespoke"), ("bespoke", "morphofold.fenicsx")])
def test_neither_engine_imports_the_other(engine, other):
    assert _violations(_files(engine), (other,)) == []


def test_the_engine_neutral_modules_import_neither_engine():
    files = _files(*ENGINE_NEUTRAL)
    assert len(files) > 10  # the packages were found
    assert _violations(files, ENGINES) == []


def test_the_simulation_layer_imports_an_engine_only_where_the_scene_picks_it():
    picker_file, picker = ENGINE_PICKER
    others = [f for f in _files("simulation") if f.relative_to(PACKAGE).as_posix() != picker_file]
    assert _violations(others, ENGINES) == []
    assert _violations([PACKAGE / picker_file], ENGINES, allowed_function=picker) == []
    # and the picker does import both (the scene's [solver] engine decides which one loads)
    picked = {m for m, function, _ in imports(PACKAGE / picker_file) if function == picker}
    assert {"morphofold.bespoke.engine", "morphofold.fenicsx.engine"} <= picked


def test_the_sensitivity_layer_imports_an_engine_only_through_its_backend_picker():
    picker_file, picker = SENSITIVITY_PICKER
    others = [f for f in _files("sensitivity") if f.relative_to(PACKAGE).as_posix() != picker_file]
    assert len(others) >= 3
    assert _violations(others, ENGINES) == []
    assert _violations([PACKAGE / picker_file], ENGINES, allowed_function=picker) == []
    picked = {m for m, function, _ in imports(PACKAGE / picker_file) if function == picker}
    assert "morphofold.bespoke.sensitivity" in picked
