"""Exception hierarchy of siamsa_core.

Every error that the package raises on purpose derives from :class:`SiamSAError`, so a caller
(the CLI, the ROS node) can catch one type and show its message instead of a traceback.
"""


class SiamSAError(Exception):
    """Base class of all errors raised by siamsa_core."""


class ConfigError(SiamSAError, ValueError):
    """A configuration value is invalid or inconsistent (preset name, width, device, ...)."""


class InvalidInputError(SiamSAError, ValueError):
    """An image, box or tensor given to the tracker or the network breaks its input contract."""


class ModelLoadError(SiamSAError):
    """A checkpoint cannot be read, or does not match the model it is loaded into."""


class DatasetError(SiamSAError):
    """A dataset folder or annotation file is missing, malformed or inconsistent."""


class ExportError(SiamSAError):
    """A model cannot be exported or an exported artifact fails its checks."""


class NotInitializedError(SiamSAError, RuntimeError):
    """A tracker was asked to update before it was initialised on a target."""


class NoProposalError(SiamSAError):
    """A click-to-track proposal found no box it is confident in (click again or drag a box)."""
