"""Extensions from other distributions, through Python entry points.

A distribution adds block types (or integration methods, optimisers, losses,
learners, export formats) by declaring entry points in its ``pyproject.toml``:

    [project.entry-points."motorblocks.blocks"]
    example = "motorblocks_example_blocks"              # a module: importing it registers its @register'ed classes
    leaky = "my_blocks.filters:LeakyIntegrator"         # one class, registered under its class name

A ``Registry`` made with a ``group`` loads that group here once, the first
time it is consulted (the diagram loader asking for a block type, the CLI
listing its choices), not when motorblocks is imported.  What a plugin
registers is remembered with its ``Source`` (distribution, version, entry
point), so listings can say where a type comes from and a clash names both
sides.  A plugin that fails to import, names something that is neither a
module nor an extension class, or registers a name already taken is a
``PluginError``: one line, raised again on every later consultation, so the
command that needs the registry exits 2 with it and the others (``--help``)
are untouched.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from types import ModuleType
from typing import Any

from .errors import RegistryError


class PluginError(RegistryError):
    """A plugin could not be loaded: it failed to import, named the wrong thing, or took a taken name."""


@dataclass(frozen=True)
class Source:
    """Where a plugin's extension comes from: its distribution and entry point."""

    dist: str
    version: str
    entry: str
    group: str

    def __str__(self) -> str:
        return f"{self.dist} {self.version}"

    def where(self) -> str:
        return f"plugin {self.dist} {self.version} (entry point '{self.entry}' in group {self.group})"


def source_of(ep: EntryPoint, group: str) -> Source:
    """The distribution (name, version) and the text of entry point ``ep``."""
    dist = getattr(ep, "dist", None)
    name = (dist.metadata["Name"] if dist is not None else None) or "an unknown distribution"
    version = (dist.version if dist is not None else None) or "?"
    return Source(name, version, f"{ep.name} = {ep.value}", group)


def load(registry) -> None:
    """Register every entry point of ``registry.group`` (``registry``: a ``core.registry.Registry``, which calls
    this on first use), sorted by distribution and name (so a clash reads
    the same every time); PluginError at the first that fails."""
    group = registry.group
    eps = sorted(entry_points(group=group), key=lambda ep: (source_of(ep, group).dist.lower(), ep.name))
    for ep in eps:
        src = source_of(ep, group)
        with registry.loading(src):
            obj = _import(ep, src)
            _add(registry, obj, src)


def _import(ep: EntryPoint, src: Source) -> Any:
    """What the entry point names (importing its module registers what it decorates)."""
    try:
        return ep.load()
    except PluginError:
        raise
    except RegistryError as e:  # a decorated class under a taken name: the message names both sides
        raise PluginError(str(e)) from None
    except (Exception, SystemExit) as e:
        raise PluginError(f"{src.where()} failed to import: {type(e).__name__}: {one_line(e)}; "
                          f"fix it, or uninstall it (pip uninstall {src.dist})") from None


def _add(registry, obj: Any, src: Source) -> None:
    base = registry.base
    what = base.__name__ if base is not None else "class"
    if isinstance(obj, ModuleType):
        prefix = obj.__name__ + "."
        if not any(c.__module__ == obj.__name__ or c.__module__.startswith(prefix) for c in registry.values()):
            raise PluginError(f"{src.where()}: module {obj.__name__} registers no {registry.kind}; "
                              f"decorate its {what} subclasses (@register), or name one class "
                              f"('{obj.__name__}:ClassName')")
        return
    if isinstance(obj, type) and (base is None or issubclass(obj, base)):
        try:
            registry.register(obj)
        except RegistryError as e:
            raise PluginError(str(e)) from None
        return
    raise PluginError(f"{src.where()} names {_a(obj)}, which is neither a module nor a {what} subclass; "
                      f"expected 'package.module' (its registered classes) or 'package.module:ClassName'")


def one_line(e: BaseException) -> str:
    """The first non-empty line of an exception's text (at most 200 characters)."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    text = lines[0] if lines else repr(e)
    return text if len(text) <= 200 else text[:197] + "..."


def _a(obj: Any) -> str:
    if isinstance(obj, type):
        return f"the class {obj.__module__}.{obj.__qualname__}"
    name = getattr(obj, "__qualname__", None)
    kind = type(obj).__name__
    return f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}" + (f" ({name})" if name else "")
