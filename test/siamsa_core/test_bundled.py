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


def test_bundled_graphs_hold_no_unused_constants():
    """Every initializer and ``Constant`` of the bundled graphs is read by a node or is an
    output (the folded slices' constants are dropped at export)."""
    import onnx

    from siamsa_core.deploy.onnx_export import drop_unused_constants

    for name in ('template.onnx', 'track.onnx'):
        graph = onnx.load(os.path.join(bundled.BUNDLED_GRAPHS, name)).graph
        assert drop_unused_constants(graph) == 0, (name, REGENERATE)


def test_drop_unused_constants_removes_only_what_nothing_reads():
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    used = numpy_helper.from_array(np.ones((1, 2), np.float32), 'used')
    unused = numpy_helper.from_array(np.zeros((3,), np.int64), 'unused')
    nodes = [helper.make_node('Constant', [], ['dead'], value=numpy_helper.from_array(
                 np.array([1], np.int64))),
             helper.make_node('Constant', [], ['dead2_in'], value=numpy_helper.from_array(
                 np.array([2], np.int64))),
             helper.make_node('Identity', ['dead2_in'], ['dead2']),
             helper.make_node('Add', ['x', 'used'], ['y'])]
    graph = helper.make_graph(nodes, 'g', [helper.make_tensor_value_info(
        'x', TensorProto.FLOAT, [1, 2])], [helper.make_tensor_value_info(
            'y', TensorProto.FLOAT, [1, 2])], initializer=[used, unused])
    from siamsa_core.deploy.onnx_export import drop_unused_constants

    # 'dead' and 'unused' go; the Identity's Constant is read, so it stays (no node pruning).
    assert drop_unused_constants(graph) == 2
    assert [i.name for i in graph.initializer] == ['used']
    assert [n.output[0] for n in graph.node] == ['dead2_in', 'dead2', 'y']
    onnx.checker.check_model(helper.make_model(graph), full_check=True)


def test_a_session_on_the_bundled_graphs_prints_no_onnx_runtime_warning():
    """A torch-free node start opens both graphs with ONNX Runtime: no "Removing initializer"
    (or any other) warning at its default log level, in a fresh process (ORT writes to fd 2)."""
    code = ('import onnxruntime as ort; from siamsa_core import bundled; '
            'from siamsa_core.deploy.runtimes import OnnxBackend; '
            'OnnxBackend(bundled.BUNDLED_GRAPHS); '
            '[ort.InferenceSession(f"{bundled.BUNDLED_GRAPHS}/{n}.onnx", '
            'providers=["CPUExecutionProvider"]) for n in ("template", "track")]; print("ok")')
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=300, env={**os.environ, 'PYTHONPATH': REPO_ROOT})
    assert proc.returncode == 0 and proc.stdout.strip() == 'ok', proc.stderr[-2000:]
    assert 'Removing initializer' not in proc.stderr, proc.stderr[-2000:]
    assert ':onnxruntime:' not in proc.stderr, proc.stderr[-2000:]
