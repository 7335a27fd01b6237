"""The model + backend builder's choice object."""

import pytest

from siamsa_core.deploy.builder import ModelChoice
from siamsa_core.errors import ConfigError


def test_a_checkpoint_and_random_weights_exclude_each_other():
    with pytest.raises(ConfigError, match='exclude each other'):
        ModelChoice(checkpoint='model.pt', random_weights=True)
    assert ModelChoice(random_weights=True).random_weights
