"""The layer contracts of pyproject.toml ([tool.importlinter], docs/architecture.md): they hold on
the tree, and they fail on a temporary copy in which a core module imports a service."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
# where each top-level package lives in the tree (pyproject.toml's package-dir)
PACKAGES = {"fsg": "shared/fsg", "fsg_inference": "services/inference", "fsg_executor": "services/executor",
            "fsg_tools": "tools"}


def lint_imports(root: Path, src: Path) -> subprocess.CompletedProcess:
    """`lint-imports` with the contracts of root/pyproject.toml on the packages under `src`."""
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", "--config", str(root / "pyproject.toml")],
                          cwd=root, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(src)},
                          capture_output=True, text=True, timeout=120)


def copy_tree(dst: Path) -> Path:
    """The four packages laid out under dst/src by their import names, and pyproject.toml."""
    src = dst / "src"
    for name, rel in PACKAGES.items():
        shutil.copytree(REPO / rel, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.md", "*.typed"))
    shutil.copy(REPO / "pyproject.toml", dst / "pyproject.toml")
    return src


def test_contracts_hold_on_the_tree(tmp_path):
    r = lint_imports(tmp_path, copy_tree(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 kept, 0 broken" in r.stdout


def lint_with(tmp_path, module: str, line: str) -> str:
    """lint-imports' report on a copy of the tree in which `module` (a path under src) gets `line`;
    asserts that it fails."""
    src = copy_tree(tmp_path)
    path = src / module
    path.write_text(path.read_text() + f"\n\n{line}  # noqa\n")
    r = lint_imports(tmp_path, src)
    assert r.returncode != 0, r.stdout
    return r.stdout


def test_a_core_module_importing_a_service_breaks_both_contracts(tmp_path):
    out = lint_with(tmp_path, "fsg/geometry/pinhole.py", "def _violation():\n    from fsg_executor import client")
    assert "one direction: core <- services <- tools BROKEN" in out
    assert "fsg imports no service and no tool BROKEN" in out
    assert "fsg.geometry.pinhole -> fsg_executor.client" in out


def test_a_service_importing_a_tool_breaks_the_layers(tmp_path):
    out = lint_with(tmp_path, "fsg_executor/journal.py", "import fsg_tools.sim_cell")
    assert "one direction: core <- services <- tools BROKEN" in out
    assert "fsg imports no service and no tool KEPT" in out


def test_one_service_importing_the_other_breaks_the_layers(tmp_path):
    out = lint_with(tmp_path, "fsg_inference/publisher.py", "import fsg_executor.client")
    assert "one direction: core <- services <- tools BROKEN" in out


def test_every_package_is_built_and_every_module_is_in_the_layout():
    """pyproject.toml lists every package of the tree (a wheel without one breaks the image), and the
    README's Layout names every module of the services, the tools and the core's top level."""
    import tomllib

    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    for name, rel in PACKAGES.items():
        for init in (REPO / rel).rglob("__init__.py"):
            sub = init.parent.relative_to(REPO / rel).parts
            assert ".".join((name, *sub)) in listed, f"pyproject.toml does not list {'.'.join((name, *sub))}"
    readme = (REPO / "README.md").read_text()
    layout = readme[readme.index("## Layout"):readme.index("## Conventions")]
    for rel in ("shared/fsg", "services/inference", "services/inference/routes", "services/executor",
                "services/executor/adapters", "tools", "tools/bench"):
        for p in (REPO / rel).iterdir():
            if p.suffix == ".py" and p.name != "__init__.py" or p.is_dir() and (p / "__init__.py").exists():
                assert p.name in layout, f"README Layout does not name {p.relative_to(REPO)}"
