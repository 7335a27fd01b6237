"""The bundled default model as graphs (``weights/default_onnx``) is what ``siamsa export``
writes from ``weights/default.pt`` (regenerate with ``make default-onnx``)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from siamsa_core import bundled
from siamsa_core.deploy.graphs import MANIFEST_FILE, graph_metadata, weights_sha256
from siamsa_core.deploy.onnx_export import PARITY_TOLERANCE, compare_outputs
from siamsa_core.deploy.runtimes import OnnxBackend
from siamsa_core.network.checkpoint import file_sha256, load_model
from test.conftest import REPO_ROOT

REGENERATE = 'the bundled graphs are stale: run `make default-onnx` and commit them'


@pytest.fixture(scope='module')
def fresh_export(tmp_path_factory):
    """``siamsa export`` of the bundled checkpoint, as ``make default-onnx`` runs it."""
    out = str(tmp_path_factory.mktemp('default_onnx'))
    subprocess.run([sys.executable, '-m', 'siamsa_core.cli', 'export', '--checkpoint',
                    bundled.BUNDLED_WEIGHTS, '--threads', '1', '--out', out],
                   cwd=REPO_ROOT, check=True, capture_output=True, timeout=600,
                   env={**os.environ, 'PYTHONPATH': REPO_ROOT})
    return out


def test_bundled_graphs_link_to_the_bundled_checkpoint():
    folder = bundled.bundled_graphs()
    assert folder == bundled.BUNDLED_GRAPHS
    with open(os.path.join(folder, MANIFEST_FILE), encoding='utf-8') as handle:
        manifest = json.load(handle)
    assert manifest['siamsa.provenance.checkpoint_file'] == 'default.pt'
    assert manifest['siamsa.provenance.checkpoint_sha256'] == file_sha256(
        bundled.BUNDLED_WEIGHTS), REGENERATE
    assert manifest['siamsa.weights_sha256'] == weights_sha256(
        load_model(bundled.BUNDLED_WEIGHTS)), REGENERATE
    for name in ('template.onnx', 'track.onnx'):
        meta = graph_metadata(os.path.join(folder, name))
        assert {k: v for k, v in meta.items() if k != 'siamsa.graph'} == {
            k: v for k, v in manifest.items() if k != 'files'}, name
    assert OnnxBackend(folder).tracker_defaults == load_model(
        bundled.BUNDLED_WEIGHTS).checkpoint_metadata['tracker_defaults'], REGENERATE


def test_bundled_graphs_are_what_export_writes(fresh_export):
    for name in ('template.onnx', 'track.onnx'):
        assert graph_metadata(os.path.join(bundled.BUNDLED_GRAPHS, name)) == graph_metadata(
            os.path.join(fresh_export, name)), REGENERATE
    shipped, fresh = OnnxBackend(bundled.BUNDLED_GRAPHS), OnnxBackend(fresh_export)
    rng = np.random.default_rng(3)
    for _ in range(3):
        z = rng.uniform(0, 255, (1, 3, 127, 127)).astype(np.float32)
        x = rng.uniform(0, 255, (1, 3, 287, 287)).astype(np.float32)
        features = shipped.template(z)
        for a, b in zip(features, fresh.template(z)):
            np.testing.assert_allclose(a, b, atol=PARITY_TOLERANCE, rtol=0)
        got, want = shipped.track(x, features), fresh.track(x, features)
        for name in want:
            np.testing.assert_allclose(got[name], want[name], atol=PARITY_TOLERANCE, rtol=0)


def test_bundled_graphs_match_the_torch_model():
    model = load_model(bundled.BUNDLED_WEIGHTS)
    rng = np.random.default_rng(4)
    pairs = [(rng.uniform(0, 255, (1, 3, 127, 127)).astype(np.float32),
              rng.uniform(0, 255, (1, 3, 287, 287)).astype(np.float32)) for _ in range(2)]
    diffs = compare_outputs(model, OnnxBackend(bundled.BUNDLED_GRAPHS), pairs)
    assert max(diffs.values()) <= PARITY_TOLERANCE, diffs


def test_missing_bundled_graphs_are_a_clear_error(monkeypatch, tmp_path):
    from siamsa_core.errors import ConfigError

    monkeypatch.setattr(bundled, 'BUNDLED_GRAPHS', str(tmp_path))
    with pytest.raises(ConfigError, match='no default graphs are bundled.*template.onnx'):
        bundled.bundled_graphs()
