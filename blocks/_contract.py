"""Holding a block's equations to its declarations.

Composition calls ``ode()``, ``output()`` and ``update()`` through
``equations()``, which holds them to the declarations: a value for every
declared port and state and nothing else, the declared sizes, expressions of
the given symbols only.  A mistake in the block's code is a ContractError,
a BlockError naming the block type, the instance, the port or state and the
sizes.
"""
from __future__ import annotations

import numbers
import re
from typing import Any, Iterable, Mapping

import casadi as ca
import numpy as np

from motorblocks.core.errors import BlockError

from ._core import Block, ContractError, Port, State

class Declared(dict):
    """The ``x``, ``u`` or ``p`` handed to ode()/output(): a plain dict whose
    failed look-up says which name was read and which are declared."""

    def __init__(self, kind: str, items: Mapping[str, Any]):
        super().__init__(items)
        self.kind = kind

    def __missing__(self, name: Any) -> Any:
        raise UndeclaredName(self.kind, name, list(self))


class UndeclaredName(KeyError):
    """ode()/output() read a name its block did not declare."""

    def __init__(self, kind: str, name: Any, declared: list[str]):
        super().__init__(name)
        self.kind, self.name, self.declared = kind, name, declared


#: per equation method: the declarations it answers, and what one of them is called
_DECLARED = {"output": "outputs", "ode": "continuous", "update": "discrete"}
_WHAT = {"output": "output port", "ode": "state", "update": "discrete state"}


def equations(block: Block, name: str, t: ca.SX, x: Mapping, u: Mapping, p: Mapping
              ) -> tuple[dict[str, ca.SX], dict[str, ca.SX], dict[str, ca.SX]]:
    """``block.output``, ``block.ode`` and ``block.update`` of instance ``name`` on
    the symbols ``t, x, u, p`` (SX; MX for a matrix form), checked against the declarations: one column
    per output port, per continuous state (ode) and per discrete state (update).
    A mistake in the block's code is a ContractError naming the type, ``name``,
    the port or state and the sizes."""
    x, u, p = Declared("state", x), Declared("input", u), Declared("parameter", p)
    own = [t, *x.values(), *u.values(), *(ca.vec(v) for v in p.values())]
    found = []
    for method, declared in (("output", block.outputs), ("ode", block.continuous()), ("update", block.discrete())):
        if method == "update" and not declared:
            found.append({})
            continue
        result = _call(block, name, method, t, x, u, p)
        found.append(_columns(block, name, method, result, declared, type(t)))
        if not isinstance(t, ca.MX):  # a matrix form re-runs code this check has passed in SX
            _own_symbols(block, name, method, found[-1], own)
    return found[0], found[1], found[2]


def _where(block: Block, name: str) -> str:
    return f"{type(block).__name__} {name!r}"


def _names(names: Iterable[str]) -> str:
    return ", ".join(repr(n) for n in names) or "none"


def _call(block: Block, name: str, method: str, t: ca.SX, x: Declared, u: Declared, p: Declared) -> Any:
    """What ``block.<method>(t, x, u, p)`` returns; what its code raises, as a ContractError."""
    where = f"{_where(block, name)}: {method}()"
    try:
        return getattr(block, method)(t, x, u, p)
    except BlockError:
        raise
    except UndeclaredName as e:
        raise ContractError(method, f"{where} read {e.kind} {e.name!r}, which is not declared; "
                                    f"declared {e.kind}s: {_names(e.declared)}") from e
    except KeyError as e:
        given = f"states {_names(x)}; inputs {_names(u)}; parameters {_names(p)}"
        raise ContractError(method, f"{where} raised KeyError {e}; the names it is given are {given}") from e
    except NotImplementedError as e:
        raise ContractError(method, f"{where} is not implemented (NotImplementedError); define {method}(t, x, u, p) "
                                    f"returning a value for each of {_names(getattr(block, _DECLARED[method]))}") from e
    except Exception as e:
        raise ContractError(method, f"{where} raised {type(e).__name__}: {_last_line(e)}") from e


def _last_line(e: Exception) -> str:
    """The informative part of an exception's text (CasADi's last line, without its source location)."""
    lines = [ln for ln in str(e).splitlines() if ln.strip()]
    return re.sub(r"^\S*\.(?:cpp|hpp|h):\d+:\s*", "", lines[-1]) if lines else repr(e)


def _columns(block: Block, name: str, method: str, result: Any, declared: Mapping[str, Port | State],
             sym: type = ca.SX) -> dict[str, ca.SX]:
    """``result`` as {declared name: SX column of the declared size}; ContractError where it is not."""
    where, what = f"{_where(block, name)}: {method}()", _WHAT[method]
    if not isinstance(result, Mapping):
        raise ContractError(method, f"{where} returned {_a(result)}; expected a dict {{{what} name: value}} "
                                    f"for the declared {what}s {_names(declared)}")
    for key in result:
        if key not in declared:
            raise ContractError(method, f"{where} returned {key!r}, which is not a declared {what}; "
                                        f"declared {what}s: {_names(declared)}")
    out = {}
    for key, decl in declared.items():
        if key not in result:
            raise ContractError(key, f"{where} returned nothing for {what} {key!r}, declared size {decl.size}; "
                                     f"it must return a value for every declared {what}: {_names(declared)}")
        out[key] = _column(f"{where} returned", f"{what} {key!r}", key, result[key], decl.size, sym)
    return out


def _column(returned: str, what: str, key: str, value: Any, size: int, sym: type = ca.SX) -> ca.SX:
    """``value`` as a column of ``size`` elements of the symbol type ``sym`` (SX; MX for a System's
    matrix form); ContractError (starting with ``returned``, e.g. "CTRNN 'cpg': ode() returned") if it is not one."""
    if isinstance(value, sym):
        e = value
    elif isinstance(value, ca.DM):
        e = sym(value)
    elif (isinstance(value, numbers.Real) and not isinstance(value, bool)) or (
            isinstance(value, np.ndarray) and value.dtype.kind in "iuf" and value.ndim <= 2):
        e = sym(ca.DM(np.asarray(value, dtype=float)))
    else:
        other = ca.MX if sym is ca.SX else ca.SX
        hint = f" (blocks are written on the x, u, p given: {sym.__name__} here)" if isinstance(value, other) else ""
        raise ContractError(key, f"{returned} {_a(value)} for {what} (declared size {size}); "
                                 f"expected a CasADi {sym.__name__} expression or a number/array{hint}")
    if e.numel() != size:
        raise ContractError(key, f"{returned} size {e.numel()} for {what}, declared {size}")
    if e.shape != (size, 1):
        raise ContractError(key, f"{returned} shape {e.shape[0]}x{e.shape[1]} for {what}, declared a column of size {size} ({size}x1)")
    return e


def _a(value: Any) -> str:
    """'a list', 'None', 'a casadi.MX' for messages."""
    if value is None:
        return "None"
    t = type(value)
    qual = t.__name__ if t.__module__ == "builtins" else f"{t.__module__.split('.')[0]}.{t.__name__}"
    return f"{'an' if qual[0].lower() in 'aeiou' else 'a'} {qual}"


def _own_symbols(block: Block, name: str, method: str, exprs: dict[str, ca.SX], own: list[ca.SX]) -> None:
    """ContractError if an expression depends on symbols other than the block's own ``t, x, u, p``."""
    if not exprs:
        return
    check = ca.Function("contract", [ca.vertcat(*own)], list(exprs.values()), {"allow_free": True})
    if not check.has_free():
        return
    free = check.free_sx()
    for key, e in exprs.items():
        used = [s for s in free if ca.depends_on(e, s)]
        if used:
            raise ContractError(key, f"{_where(block, name)}: {method}() returned, for {_WHAT[method]} {key!r}, an expression "
                                     f"of symbols that are not this block's t, x, u or p: {', '.join(str(s) for s in used)}; "
                                     f"build it only from the arguments of {method}() (a block creates no symbols of its own)")
