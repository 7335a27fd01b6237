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
