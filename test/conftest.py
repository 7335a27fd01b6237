"""Shared fixtures: paths to ../shared (reference vectors, datasets) and small models."""

import os

import numpy as np
import pytest
import torch

# The reference vectors were made at 2 threads on an AVX-512 CPU. oneDNN's summation order in
# the template convolutions depends on the thread count, and the tii22 HW attention amplifies
# last-ulp differences on real frames, so the exact-match tests pin the count (README).
torch.set_num_threads(2)

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.environ.get('SIAMSA_SHARED', os.path.join(os.path.dirname(REPO_ROOT), 'shared'))
REFERENCE = os.path.join(SHARED, 'reference')
VAL_DATASET = os.path.join(SHARED, 'datasets', 'val')
VARIANT_FILES = {'iros22': 'iros', 'tii22': 'tii'}
# tii22's HW attention has energies in the thousands on real frames, so the float32 summation
# order of the kernels (CPU, torch or ONNX Runtime) moves two near-ties of the reference clip
# (frames 1 and 9) by a fraction of a pixel: torch exact (1e-3 px) on the AVX-512 Xeon, 0.002
# and 0.097 px on an AVX2-only AMD EPYC (Zen 3); ONNX Runtime within 0.25 px on the Xeon, 0.263
# px on the EPYC. Every other step is exact; iros22 is within 1.4e-4 px on every frame.
NEAR_TIE_FRAMES = {'iros22': 0, 'tii22': 2}
NEAR_TIE_PX = {'iros22': 1e-3, 'tii22': 0.35}
NEAR_TIE_SCORE = {'iros22': 1e-5, 'tii22': 0.02}


def _require(path):
    if not os.path.exists(path):
        raise FileNotFoundError(f'test data missing: {path} (set SIAMSA_SHARED to the shared/ '
                                'folder that holds reference/ and datasets/)')
    return path


@pytest.fixture(scope='session')
def reference_dir():
    return _require(REFERENCE)


@pytest.fixture(scope='session')
def val_dataset_root():
    return _require(VAL_DATASET)


def reference_file(variant, suffix):
    """Path of ``<variant>_small<suffix>`` in the reference folder."""
    return _require(os.path.join(REFERENCE, f'{VARIANT_FILES[variant]}_small{suffix}'))


@pytest.fixture(autouse=True)
def _seeded():
    torch.manual_seed(0)
    np.random.seed(0)
    yield
