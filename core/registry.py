"""Registries of extension classes: block types, integrators, optimisers,
losses, learners, exporters.

Every extension is one class that carries a ``name``, a one-line
``summary`` and an ``options`` schema.  A ``Registry`` maps names to those
classes; the diagram keys, CLI choices, defaults and "valid: ..." hints are
all read from it, so adding an integrator or an optimiser is one file.  A
name registered twice is refused (a silent replacement would change what an
existing diagram means).

A registry made with an entry-point ``group`` also takes extensions from
other installed distributions (``core/plugins.py``), loaded once, the first
time it is consulted.
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Iterator, Mapping, TypeVar

from .errors import RegistryError, valid_hint
from .options import Schema, read_options

T = TypeVar("T")


class Registry(Mapping[str, type]):
    """Name -> extension class, for one kind of extension."""

    def __init__(self, kind: str, group: str | None = None, base: type | None = None, by_class_name: bool = False):
        self.kind = kind
        #: the entry-point group whose plugins this registry takes (None: built-ins only)
        self.group = group
        #: what a plugin's class must subclass
        self.base = base
        #: register classes under their class name (block types), not their ``name`` attribute
        self.by_class_name = by_class_name
        self._items: dict[str, type] = {}
        self._sources: dict[str, Any] = {}  # name -> plugins.Source, for the names a plugin registered
        self._plugins = "no" if group is None else "pending"  # -> "loading" -> "done" | "failed"
        self._loading_from: Any = None
        self._error: str = ""

    # -- Mapping (consulting it loads the plugins, once) -------------------------
    def __getitem__(self, name: str) -> type:
        return self._entries()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries())

    def __len__(self) -> int:
        return len(self._entries())

    # -- plugins -----------------------------------------------------------------
    def _entries(self) -> dict[str, type]:
        """Every entry, the plugins' included (loaded on the first call; PluginError while one is broken)."""
        if self._plugins in ("no", "done", "loading"):
            return self._items
        from .plugins import PluginError, load

        if self._plugins == "pending":
            self._plugins = "loading"  # a plugin consulting this registry while it loads sees it as it is
            try:
                load(self)
            except PluginError as e:
                self._plugins, self._error = "failed", str(e)
                raise
            except BaseException:  # interrupted (or a fault of the loader itself): try again next time
                self._plugins = "pending"
                raise
            self._plugins = "done"
            return self._items
        raise PluginError(self._error)

    @contextmanager
    def loading(self, source: Any) -> Iterator[None]:
        """Registrations made meanwhile come from plugin ``source``."""
        self._loading_from = source
        try:
            yield
        finally:
            self._loading_from = None

    def source(self, name: str) -> Any:
        """The plugins.Source of the entry ``name``, None for a built-in one (loads nothing)."""
        return self._sources.get(name)

    def builtins(self) -> dict[str, type]:
        """The entries not from plugins, without loading any."""
        return {n: c for n, c in self._items.items() if n not in self._sources}

    def choices(self) -> list[str]:
        """The names, for a command line's choices: like ``names()``, but a broken plugin leaves its names
        out instead of raising (the command that consults the registry reports it)."""
        from .plugins import PluginError

        try:
            return self.names()
        except PluginError:
            return list(self._items)

    # -- registration ----------------------------------------------------------
    def register(self, cls: type[T] | None = None, *, name: str | None = None) -> Any:
        """Class decorator (``@REG.register`` or ``@REG.register(name="x")``).

        The name is ``name``, else the class attribute ``name`` (not in a
        registry ``by_class_name``), else the class name.  A second, different
        class under a taken name is refused, naming both (and the plugin each
        came from, if any).
        """

        def add(c: type[T]) -> type[T]:
            key = name or (c.__name__ if self.by_class_name else c.__dict__.get("name") or c.__name__)
            if not isinstance(key, str) or not key:
                raise RegistryError(f"{self.kind} {c.__qualname__}: needs a non-empty name")
            old = self._items.get(key)
            if old is not None and old is not c and _origin(old) != _origin(c):
                raise RegistryError(
                    f"{self.kind} {key!r} is already registered (by {self._who(old, self._sources.get(key))}); "
                    f"{self._who(c, self._loading_from)} must choose another name")
            self._items[key] = c
            if self._loading_from is not None and old is None:
                self._sources[key] = self._loading_from
            return c

        return add(cls) if cls is not None else add

    @staticmethod
    def _who(c: type, source: Any) -> str:
        if source is not None:
            return f"{_origin(c)} from {source.where()}"
        return f"the built-in {_origin(c)}" if c.__module__.startswith("motorblocks.") else _origin(c)

    def get_class(self, name: Any, where: str = "") -> type:
        """The class registered as ``name``; RegistryError naming the valid ones otherwise."""
        items = self._entries()
        if isinstance(name, str) and name in items:
            return items[name]
        shown = name if isinstance(name, str) else repr(name)
        prefix = f"{where}: " if where else ""
        raise RegistryError(f"{prefix}unknown {self.kind} {shown!r}; {self.hint(str(name))}")

    def hint(self, name: str) -> str:
        return valid_hint(name, list(self._entries()))

    def names(self) -> list[str]:
        return list(self._entries())

    def schema(self, name: str) -> Schema:
        return getattr(self._entries()[name], "options", {})

    def create(self, name: str, config: Mapping[str, Any] | None = None, **extra: Any) -> Any:
        """An instance of ``name`` with ``config`` checked against its schema
        (OptionErrors with every problem otherwise); ``extra`` goes to the
        constructor unchecked (things a caller supplies, not a file)."""
        cls = self.get_class(name)
        opts = read_options(f"{self.kind} {name}", getattr(cls, "options", {}), config or {})
        return cls(**opts, **extra)

    def table(self) -> list[tuple[str, str]]:
        """(name, one-line summary) of every entry, for listings."""
        return [(n, getattr(c, "summary", "") or (c.__doc__ or "").strip().split("\n")[0]) for n, c in self._entries().items()]


def _origin(c: type) -> str:
    return f"{c.__module__}.{c.__qualname__}"

