"""The package version, in one place: setup.py reads this file, package.xml is checked against
it (test/siamsa_ros/test_packaging.py), and ``siamsa_core.__version__`` re-exports it."""

__version__ = '0.1.0'
