"""diffproxy: inverse procedural material modelling with differentiable proxies."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("diffproxy")      # one place: pyproject.toml, through the installed metadata
except PackageNotFoundError:                # imported from a source tree that was never installed
    __version__ = "0+unknown"
