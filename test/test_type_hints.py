"""Public functions of both packages are >= 90 % type-hinted (test/type_hint_coverage.py)."""

import pytest

from test import type_hint_coverage

MINIMUM = 0.90


@pytest.mark.parametrize('package', ['siamsa_core', 'siamsa_ros'])
def test_public_functions_are_type_hinted(package):
    hinted, total, missing = type_hint_coverage.coverage(package)
    assert total > 50
    assert hinted / total >= MINIMUM, f'{hinted}/{total} hinted; without hints: {missing}'


def test_the_measure_sees_a_missing_hint(tmp_path, monkeypatch):
    package = tmp_path / 'pkg'
    package.mkdir()
    (package / '__init__.py').write_text(
        'def typed(a: int) -> int:\n    return a\n\n\ndef untyped(a):\n    return a\n\n\n'
        'def _private(a):\n    return a\n\n\nclass Thing:\n    def __init__(self, a: int):\n'
        '        self.a = a\n\n    def method(self, b) -> None:\n        pass\n')
    monkeypatch.setattr(type_hint_coverage, 'REPO_ROOT', str(tmp_path))
    hinted, total, missing = type_hint_coverage.coverage('pkg')
    assert (hinted, total) == (2, 4)
    assert sorted(missing) == ['pkg.Thing.method', 'pkg.untyped']
