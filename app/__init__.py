"""Facet: headless Phong-model mesh renderer."""

__version__ = "0.1.0"
RENDERER_VERSION = "facet-0.1.0"
