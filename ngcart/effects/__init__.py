"""Registered cartilage effects; import this package to populate the registry."""
from .base import REGISTRY, Effect, ModelContext, make_effect, register

__all__ = ["REGISTRY", "Effect", "ModelContext", "make_effect", "register"]
