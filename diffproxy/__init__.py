"""diffproxy: inverse procedural material modelling with differentiable proxies."""

__version__ = "0.1.0"
