#!/usr/bin/env python3
"""Share of public functions with complete type hints, per package (test/test_type_hints.py).

A public function is a module-level ``def`` or a method of a module-level class, whose name and
whose class's and module's names do not start with ``_`` (``__init__`` counts). It is hinted
when every parameter but ``self`` / ``cls`` is annotated and it has a return annotation
(``__init__`` needs none). Usage: ``test/type_hint_coverage.py [--list] [PACKAGE ...]``.
"""

import argparse
import ast
import os
import sys

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _hinted(node: ast.FunctionDef, method: bool) -> bool:
    args = node.args
    params = args.posonlyargs + args.args + args.kwonlyargs
    if method and params and params[0].arg in ('self', 'cls'):
        params = params[1:]
    params += [a for a in (args.vararg, args.kwarg) if a is not None]
    if any(p.annotation is None for p in params):
        return False
    return node.returns is not None or node.name == '__init__'


def public_functions(package: str):
    """Yield ``(qualified name, hinted)`` for every public function of ``package``."""
    root = os.path.join(REPO_ROOT, package)
    for folder, _, files in os.walk(root):
        for name in sorted(files):
            if not name.endswith('.py'):
                continue
            path = os.path.join(folder, name)
            rel = os.path.relpath(path, REPO_ROOT)[:-3].replace(os.sep, '.')
            if any(part.startswith('_') and part != '__init__' for part in rel.split('.')):
                continue
            if rel.endswith('.__init__'):
                rel = rel[:-len('.__init__')]
            with open(path, encoding='utf-8') as handle:
                tree = ast.parse(handle.read())
            for node in tree.body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    if not node.name.startswith('_'):
                        yield f'{rel}.{node.name}', _hinted(node, False)
                elif isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
                    for item in node.body:
                        if (isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef))
                                and (not item.name.startswith('_') or item.name == '__init__')):
                            yield f'{rel}.{node.name}.{item.name}', _hinted(item, True)


def coverage(package: str):
    """``(hinted, total, [names without hints])`` of ``package``."""
    found = list(public_functions(package))
    missing = [name for name, ok in found if not ok]
    return len(found) - len(missing), len(found), missing


def main(argv=None) -> int:
    """Print the coverage of each package (and with ``--list`` the functions without hints)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('packages', nargs='*', default=['siamsa_core', 'siamsa_ros'])
    parser.add_argument('--list', action='store_true', help='list the functions without hints')
    args = parser.parse_args(argv)
    for package in args.packages:
        hinted, total, missing = coverage(package)
        print(f'{package}: {hinted}/{total} public functions hinted '
              f'({100.0 * hinted / max(total, 1):.1f} %)')
        if args.list:
            print('\n'.join(f'  {name}' for name in missing))
    return 0


if __name__ == '__main__':
    sys.exit(main())
