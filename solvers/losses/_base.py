"""The loss contract: a functional of the trajectory, declared by name.

A loss reads its own keys of [training] (its ``options``), checks them
against the composed System when the diagram is loaded (``parse``), and
builds, for a rollout, the per-sample error ``err(t, x, u, p)`` whose
squares are summed with sample weights ``w_k`` (``build``).
"""
from __future__ import annotations

from motorblocks.core.registry import Registry

from typing import Any, ClassVar

from motorblocks.core.options import Schema


class Loss:
    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    #: the [training] keys this loss reads
    options: ClassVar[Schema] = {}
    #: False for metrics that are scored, not differentiated (gait evaluation, later)
    differentiable: ClassVar[bool] = True

    @classmethod
    def parse(cls, data: dict, ctx, exp) -> dict[str, Any]:
        """This loss's settings from the [training] table ``data`` (problems go to ``ctx``)."""
        raise NotImplementedError


#: every loss, by name (plugins: entry-point group "motorblocks.losses")
LOSSES = Registry("loss", group="motorblocks.losses", base=Loss)
