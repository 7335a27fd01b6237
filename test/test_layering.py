"""Dependencies point one way: the layering rules of the packages, checked on their source.

Rules (README, *Repository layout*): the core never imports ROS; evaluation never imports the
network, the tracker or the backends (it scores boxes); the network knows no tracker, training,
deployment or runs; the simulator needs no model; inference (network, tracking, deploy) never
imports training code; and no module of the house (siamsa_core and siamsa_ros) imports another
that imports it back, even from inside a function or under ``if TYPE_CHECKING:``. Imports inside
functions count.
"""

import ast
import os
import subprocess
import sys

import pytest

from test.conftest import REPO_ROOT

ROS_MODULES = ('rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'std_srvs', 'rosbags',
               'siamsa_ros', 'builtin_interfaces', 'rosidl_runtime_py')


def _module_name(path):
    rel = os.path.relpath(path, REPO_ROOT)[:-3].replace(os.sep, '.')
    return rel[:-len('.__init__')] if rel.endswith('.__init__') else rel


def _modules(package):
    found = {}
    for folder, _, files in os.walk(os.path.join(REPO_ROOT, package)):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(folder, name)
                found[_module_name(path)] = path
    return found


def _imports(path, known):
    """Every absolute import of a file (module level and inside functions), as module names:
    ``from a.b import c`` is ``a.b.c`` when that is a module, else ``a.b``."""
    with open(path, encoding='utf-8') as handle:
        tree = ast.parse(handle.read())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = {f'{node.module}.{a.name}' for a in node.names} & set(known)
            names.update(subs)
            if len(subs) < len(node.names):
                names.add(node.module)
    return names


CORE = _modules('siamsa_core')
GRAPH = {name: _imports(path, CORE) for name, path in CORE.items()}


def _within(name, prefixes):
    return any(name == p or name.startswith(p + '.') for p in prefixes)


# (who, what it must never import, why)
RULES = [
    (('siamsa_core',), ROS_MODULES, 'the core never imports ROS'),
    (('siamsa_core.evaluation',),
     ('siamsa_core.network', 'siamsa_core.tracking', 'siamsa_core.deploy', 'torch'),
     'evaluation scores boxes: no network, tracker or backend'),
    (('siamsa_core.network',),
     ('siamsa_core.tracking', 'siamsa_core.training', 'siamsa_core.deploy', 'siamsa_core.runs'),
     'the network knows no tracker or training code'),
    (('siamsa_core.sim',),
     ('siamsa_core.network', 'siamsa_core.tracking', 'siamsa_core.deploy', 'torch'),
     'the simulator needs no model'),
    (('siamsa_core.network', 'siamsa_core.tracking', 'siamsa_core.deploy'),
     ('siamsa_core.training',), 'inference never imports training code'),
    (('siamsa_core.datasets',),
     ('siamsa_core.network', 'siamsa_core.tracking', 'siamsa_core.deploy',
      'siamsa_core.training', 'torch'), 'dataset readers read files, nothing more'),
]


@pytest.mark.parametrize('who,forbidden,why', RULES, ids=[r[2] for r in RULES])
def test_layering_rule(who, forbidden, why):
    offenders = sorted(f'{module} imports {name}' for module, names in GRAPH.items()
                       if _within(module, who) for name in names if _within(name, forbidden))
    assert offenders == [], why


def import_cycles(graph):
    """The import circles of ``graph`` (module -> the modules it imports), each as a sorted list.

    Tarjan's strongly connected components over the modules of ``graph`` (imports of modules
    outside it are ignored); a component of more than one module, or a module importing itself,
    is a circle.
    """
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(module):
        index[module] = low[module] = len(index)
        stack.append(module)
        on_stack.add(module)
        for other in sorted(set(graph[module]) & set(graph)):
            if other not in index:
                visit(other)
                low[module] = min(low[module], low[other])
            elif other in on_stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == module:
                    break
            if len(component) > 1 or module in graph[module]:
                cycles.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return sorted(cycles)


# The whole house: the core and the ROS package, imports inside functions and under
# ``if TYPE_CHECKING:`` included (a circle there is one refactoring away from a real one).
HOUSE_MODULES = {**CORE, **_modules('siamsa_ros')}
HOUSE = {name: _imports(path, HOUSE_MODULES) for name, path in HOUSE_MODULES.items()}


def test_the_house_has_no_import_cycle():
    assert 'siamsa_ros.bag.replay' in HOUSE and 'siamsa_core.tracking.tracker' in HOUSE
    assert import_cycles(HOUSE) == []


def test_the_cycle_finder_finds_cycles():
    """A circle of three, a pair and a self-import are found; a diamond and outside names are
    not circles."""
    graph = {'a': {'b'}, 'b': {'c', 'numpy'}, 'c': {'a'}, 'd': {'e', 'f'}, 'e': {'g'},
             'f': {'g'}, 'g': set(), 'h': {'i'}, 'i': {'h'}, 'j': {'j'}}
    assert import_cycles(graph) == [['a', 'b', 'c'], ['h', 'i'], ['j']]
    assert import_cycles({k: v for k, v in graph.items() if k in 'defg'}) == []


def test_the_cycle_finder_sees_the_old_bag_circles(tmp_path):
    """The two circles removed in issue 37, written as files and scanned like the house."""
    files = {
        'pkg/__init__.py': '',
        'pkg/bag/__init__.py': 'from pkg.bag.score import evaluate\n',
        'pkg/bag/record.py': ('from typing import TYPE_CHECKING\n'
                              'if TYPE_CHECKING:\n    from pkg.bag.replay import ReplayResult\n'),
        'pkg/bag/replay.py': 'from pkg.bag.record import write_record\n',
        'pkg/bag/score.py': 'def evaluate():\n    from pkg.target_eval import target_errors\n',
        'pkg/target_eval.py': 'def target_errors():\n    from pkg.bag import read_bag\n',
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    modules = {rel[:-3].replace('/', '.').replace('.__init__', ''): str(tmp_path / rel)
               for rel in files}
    graph = {name: _imports(path, modules) for name, path in modules.items()}
    assert import_cycles(graph) == [['pkg.bag', 'pkg.bag.score', 'pkg.target_eval'],
                                    ['pkg.bag.record', 'pkg.bag.replay']]


def test_every_subpackage_says_what_it_is():
    for name, path in CORE.items():
        if path.endswith('__init__.py'):
            with open(path, encoding='utf-8') as handle:
                doc = ast.get_docstring(ast.parse(handle.read()))
            assert doc and doc.strip(), f'{name} has no docstring'


def test_the_scan_sees_the_imports():
    """Function-level imports are found (so a rule cannot pass by seeing nothing)."""
    assert 'siamsa_core.network.pretrained' in GRAPH['siamsa_core.network.random_model']
    assert 'siamsa_core.evaluation' in GRAPH['siamsa_core.training.engine']
    assert 'torch' in GRAPH['siamsa_core.network.model']
    assert len(CORE) > 50


def test_importing_siamsa_core_loads_no_ros():
    code = ('import sys, siamsa_core, siamsa_core.cli, siamsa_core.runs.ope; '
            f'print([m for m in sys.modules if m.split(".")[0] in {ROS_MODULES!r}])')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=REPO_ROOT).stdout
    assert out.strip() == '[]'


def test_flake8():
    proc = subprocess.run([sys.executable, '-m', 'flake8', 'siamsa_core', 'siamsa_ros', 'test',
                           'setup.py'], capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _module_level_imports(path):
    """Imports that run when a module is imported: its top level (``if``/``try`` bodies
    included) minus ``if TYPE_CHECKING:`` blocks; not those inside functions."""
    with open(path, encoding='utf-8') as handle:
        body = list(ast.parse(handle.read()).body)
    names = set()
    while body:
        node = body.pop()
        if isinstance(node, ast.If):
            if not (isinstance(node.test, ast.Name) and node.test.id == 'TYPE_CHECKING'):
                body += node.body + node.orelse
        elif isinstance(node, ast.Try):
            body += node.body + node.orelse + node.finalbody
            for handler in node.handlers:
                body += handler.body
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f'{node.module}.{a.name}' for a in node.names)
    return names


# What the node and the exported-graph path load at import time must not include torch: the
# node runs where torch is not installed (test/siamsa_core/deploy/test_torch_free.py runs it).
TORCH_FREE_ENTRY_POINTS = ('siamsa_ros.node', 'siamsa_ros.params', 'siamsa_core',
                           'siamsa_core.cli', 'siamsa_core.deploy.builder',
                           'siamsa_core.deploy.runtimes', 'siamsa_core.tracking.tracker')


def test_the_inference_path_imports_no_torch_at_module_level():
    known = {**CORE, **_modules('siamsa_ros')}
    loaded, external, todo = set(), set(), list(TORCH_FREE_ENTRY_POINTS)
    while todo:
        name = todo.pop()
        parts = name.split('.')
        for i in range(1, len(parts) + 1):  # a module imports its parent packages first
            module = '.'.join(parts[:i])
            if module in loaded:
                continue
            if module not in known:
                if i == 1:
                    external.add(module)
                continue
            loaded.add(module)
            todo += sorted(_module_level_imports(known[module]))
    assert 'siamsa_core.tracking.backend' in loaded and 'numpy' in external  # the walk works
    assert 'torch' not in external, sorted(m for m in loaded
                                           if 'torch' in _module_level_imports(known[m]))
