"""Registries of extension classes: block types, integrators, optimisers,
losses, learners, exporters.

Every extension is one class that carries a ``name``, a one-line
``summary`` and an ``options`` schema.  A ``Registry`` maps names to those
classes; the diagram keys, CLI choices, defaults and "valid: ..." hints are
all read from it, so adding an integrator or an optimiser is one file.  A
name registered twice is refused (a silent replacement would change what an
existing diagram means).
"""
from __future__ import annotations

from typing import Any, Iterator, Mapping, TypeVar

from .errors import RegistryError, valid_hint
from .options import Schema, read_options

T = TypeVar("T")


class Registry(Mapping[str, type]):
    """Name -> extension class, for one kind of extension."""

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, type] = {}

    # -- Mapping ---------------------------------------------------------------
    def __getitem__(self, name: str) -> type:
        return self._items[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    # -- registration ----------------------------------------------------------
    def register(self, cls: type[T] | None = None, *, name: str | None = None) -> Any:
        """Class decorator (``@REG.register`` or ``@REG.register(name="x")``).

        The name is ``name``, else the class attribute ``name``, else the
        class name.  A second, different class under a taken name is refused.
        """

        def add(c: type[T]) -> type[T]:
            key = name or c.__dict__.get("name") or c.__name__
            if not isinstance(key, str) or not key:
                raise RegistryError(f"{self.kind} {c.__qualname__}: needs a non-empty name")
            old = self._items.get(key)
            if old is not None and old is not c and _origin(old) != _origin(c):
                raise RegistryError(
                    f"{self.kind} {key!r} is already registered (by {_origin(old)}); "
                    f"{_origin(c)} must choose another name")
            self._items[key] = c
            return c

        return add(cls) if cls is not None else add

    def get_class(self, name: Any, where: str = "") -> type:
        """The class registered as ``name``; RegistryError naming the valid ones otherwise."""
        if isinstance(name, str) and name in self._items:
            return self._items[name]
        shown = name if isinstance(name, str) else repr(name)
        prefix = f"{where}: " if where else ""
        raise RegistryError(f"{prefix}unknown {self.kind} {shown!r}; {self.hint(str(name))}")

    def hint(self, name: str) -> str:
        return valid_hint(name, list(self._items))

    def names(self) -> list[str]:
        return list(self._items)

    def schema(self, name: str) -> Schema:
        return getattr(self._items[name], "options", {})

    def create(self, name: str, config: Mapping[str, Any] | None = None, **extra: Any) -> Any:
        """An instance of ``name`` with ``config`` checked against its schema
        (OptionErrors with every problem otherwise); ``extra`` goes to the
        constructor unchecked (things a caller supplies, not a file)."""
        cls = self.get_class(name)
        opts = read_options(f"{self.kind} {name}", getattr(cls, "options", {}), config or {})
        return cls(**opts, **extra)

    def table(self) -> list[tuple[str, str]]:
        """(name, one-line summary) of every entry, for listings."""
        return [(n, getattr(c, "summary", "") or (c.__doc__ or "").strip().split("\n")[0]) for n, c in self._items.items()]


def _origin(c: type) -> str:
    return f"{c.__module__}.{c.__qualname__}"

