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
# order of the kernels (CPU, torch or ONNX Runtime) moves two near-ties of the reference clip,
# frames 1 and 9, by a fraction of a pixel: torch exact (1e-3 px) on the AVX-512 Xeon; on an
# AVX2-only AMD EPYC (Zen 3) measured per step (from the release's state before the frame)
# torch 0.002 / 0.097 px (score 3.2e-4 / 9.3e-3), ONNX Runtime 6.7e-4 / 0.263 px (7.7e-5 /
# 7.5e-3), 0.25 px on the Xeon. Every other frame: at most 1.6e-4 px and 3.2e-6 in score, both
# variants, torch and ONNX Runtime (EPYC, 2026-12-24). Only the named frames get the loose
# bound; after one, a free-running tracker carries its offset but must not grow it.
NEAR_TIE_FRAMES = {'iros22': (), 'tii22': (1, 9)}
NEAR_TIE_PX, NEAR_TIE_SCORE = 0.35, 0.02
EXACT_PX, EXACT_SCORE = 1e-3, 1e-5


def check_reference_steps(variant, errors):
    """Per-step ``errors`` ``(n, 2)`` (box px, score) of frames 1..n: exact but on the named
    near-tie frames of ``variant``."""
    for frame, (px, score) in enumerate(np.asarray(errors), start=1):
        near = frame in NEAR_TIE_FRAMES[variant]
        assert px <= (NEAR_TIE_PX if near else EXACT_PX), (frame, errors)
        assert score <= (NEAR_TIE_SCORE if near else EXACT_SCORE), (frame, errors)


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
