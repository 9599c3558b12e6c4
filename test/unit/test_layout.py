"""The layers hold: rclpy only under ros/, imports point down (core <- ros <- tools) with no
cycle, core modules import with rclpy refused, and no module outgrows one concern."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ('dz_plant', 'dz_control')


def _modules() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob('*.py')):
            name = '.'.join(f.relative_to(ROOT).with_suffix('').parts)
            mods[name.removesuffix('.__init__')] = f
    return mods


MODULES = _modules()


def _layer(module: str) -> str:
    parts = module.split('.')
    return 'tools' if 'tools' in parts else 'ros' if 'ros' in parts else 'core'


def _imports(module: str, path: Path) -> set[str]:
    """Every module named by an import in ``path``, inside functions too, resolved to the
    longest module of the package (or the external top-level name)."""
    base = module if path.name == '__init__.py' else module.rpartition('.')[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                up = base.split('.')[:len(base.split('.')) - node.level + 1]
                prefix = '.'.join(up)
                mod = f'{prefix}.{node.module}' if node.module else prefix
            else:
                mod = node.module or ''
            names = [mod] + [f'{mod}.{a.name}' for a in node.names]
        for name in names:
            target = name
            while target and target not in MODULES and '.' in target:
                target = target.rpartition('.')[0]
            out.add(target if target in MODULES else name.split('.')[0])
    out.discard(module)
    return {t for t in out if not module.startswith(t + '.')}


IMPORTS = {m: _imports(m, f) for m, f in MODULES.items()}


def test_rclpy_only_under_ros_folders() -> None:
    offenders = sorted(m for m, deps in IMPORTS.items() if 'rclpy' in deps and _layer(m) != 'ros')
    assert not offenders, f'rclpy imported outside ros/: {offenders}'


def test_imports_point_down() -> None:
    rank = {'core': 0, 'ros': 1, 'tools': 2}
    up = sorted(f'{m} -> {d}' for m, deps in IMPORTS.items() for d in deps
                if d in MODULES and rank[_layer(d)] > rank[_layer(m)])
    assert not up, f'imports pointing up a layer: {up}'


def test_a_tool_imports_no_other_tool_except_the_dispatcher() -> None:
    def tool(m: str) -> str:
        parts = m.split('.')
        return '.'.join(parts[:parts.index('tools') + 2])
    cross = sorted(f'{m} -> {d}' for m, deps in IMPORTS.items() if _layer(m) == 'tools'
                   for d in deps if d in MODULES and _layer(d) == 'tools'
                   and tool(d) != tool(m) and tool(m) != 'dz_control.tools.run'
                   and d != 'dz_control.tools')
    assert not cross, f'a tool importing another tool: {cross}'


def test_no_import_cycle() -> None:
    graph = {m: {d for d in deps if d in MODULES} for m, deps in IMPORTS.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (cycle := visit(d)):
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m)):
            pytest.fail(f'import cycle: {" -> ".join(cycle)}')


def test_core_modules_import_with_rclpy_refused() -> None:
    core = [m for m in MODULES if _layer(m) == 'core']
    probe = (
        'import importlib, sys\n'
        'class Refuse:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('rclpy refused by the layout test')\n"
        'sys.meta_path.insert(0, Refuse())\n'
        'failed = []\n'
        'for m in sys.argv[1:]:\n'
        '    try:\n'
        '        importlib.import_module(m)\n'
        '    except Exception as err:\n'
        "        failed.append(f'{m}: {type(err).__name__}: {err}')\n"
        "print('\\n'.join(failed))\n")
    result = subprocess.run([sys.executable, '-c', probe, *core], capture_output=True, text=True,
                            cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    assert not result.stdout.strip(), f'core modules needing rclpy:\n{result.stdout}'


def test_dz_run_sweep_runs_with_rclpy_refused(tmp_path: Path) -> None:
    """The offline sweep through the dz-run dispatcher never loads ROS."""
    out = tmp_path / 'sweep.json'
    probe = (
        'import sys\n'
        'class Refuse:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('rclpy refused')\n"
        'sys.meta_path.insert(0, Refuse())\n'
        'from dz_control.tools.run import main\n'
        "sys.exit(main(['sweep', 'pmsm', '-n', '2', '--duration', '0.01', '--json', sys.argv[1]]))\n")
    result = subprocess.run([sys.executable, '-c', probe, str(out)], capture_output=True,
                            text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    assert out.is_file()


def test_no_module_over_600_lines() -> None:
    big = {str(f.relative_to(ROOT)): n for f in MODULES.values()
           if (n := f.read_text().count('\n')) > 600}
    assert not big, f'split these by concern: {big}'

