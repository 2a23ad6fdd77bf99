"""Plants pidlab can control: the catalog, and custom linear models."""

from pidlab.core.plants.base import Plant, Signal

__all__ = ["Plant", "Signal"]
