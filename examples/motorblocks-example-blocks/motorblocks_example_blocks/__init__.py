"""Example motorblocks plugin: block types registered through the ``motorblocks.blocks`` entry point.

Importing this package registers its blocks (``@register``); motorblocks
imports it the first time a diagram or the CLI asks for a block type.
"""
from .hopf import Hopf
from .leaky import LeakyIntegrator

__version__ = "0.1.0"
__all__ = ["Hopf", "LeakyIntegrator"]
