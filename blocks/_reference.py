"""The block reference, generated from the block schemas (``motorblocks blocks``, ``docs/blocks.md``).

Every registered type with its one-line summary, its options (kind, default,
limits), and, for a typical instance (the defaults, or the class's
``example`` options where some are required), its ports and sizes, states
and their starts, random inputs, and parameters with groups, bounds and
initialisers, each with its unit.  Generated, so it cannot drift from the code.
"""
from __future__ import annotations

from typing import Any

from ._core import REGISTRY, Block, StartParam


def _default(opt) -> str:
    if opt.required:
        return "required"
    return "none" if opt.default is None else f"`{_toml(opt.default)}`"


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }" if v else "{}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return str(v)


def _start(s) -> str:
    st = s.start
    if isinstance(st, StartParam):
        return f"parameter `{st.param}`"
    return f"`{st}`" if not isinstance(st, (float, tuple)) else f"`{_toml(st)}`"


def _unit(block: Block, unit: str, kind: str) -> str:
    """The unit column: the unit, or what a port without one does."""
    if unit:
        return f"`{unit}`"
    if block.unit_transparent and kind in ("output", "state"):
        return "of its inputs"
    return "any" if kind == "input" else "not stated"


def block_section(name: str, cls: type[Block]) -> list[str]:
    """The reference of one block type, as markdown lines (a plugin's says which distribution it is from)."""
    out = [f"## {name}", "", cls.summary or (cls.__doc__ or "").strip().split("\n")[0], ""]
    source = REGISTRY.source(name)
    if source is not None:
        out += [f"From the {source.where()}, class `{cls.__module__}.{cls.__qualname__}`.", ""]
    doc = (cls.__doc__ or "").strip()
    if doc and doc != cls.summary:
        out += ["```", *[ln.strip() if i == 0 else ln[4:] if ln.startswith("    ") else ln
                         for i, ln in enumerate(doc.splitlines())], "```", ""]
    if cls.options:
        out += ["| option | valid values | default | what |", "| --- | --- | --- | --- |"]
        out += [f"| `{k}` | {o.describe()} | {_default(o)} | {o.doc} |" for k, o in cls.options.items()]
        out.append("")
    if cls.example is None:  # declarations that come from a file the block is given (an imported FMU)
        return out + ["Its ports and states come from the file it is given (see above); no typical instance without one.", ""]
    try:
        block = cls(**cls.example)
    except Exception as e:  # a block that cannot be made from its example: say so rather than hide it
        return out + [f"(no typical instance: {type(e).__name__}: {e})", ""]
    shown = f" (with `{_toml(dict(cls.example))}`)" if cls.example else ""
    out += [f"Declarations of a typical instance{shown}:", ""]
    rows = [f"| input | `{p.name}` | {p.size} | {_unit(block, p.unit, 'input')} | {p.doc}{' (optional)' if p.optional else ''}"
            f"{'; ' + _bounds(p) if _bounds(p) else ''} |" for p in block.inputs.values()]
    rows += [f"| output | `{p.name}` | {p.size} | {_unit(block, p.unit, 'output')} | {p.doc} |" for p in block.outputs.values()]
    rows += [f"| {'discrete state, every ' + format(s.period, 'g') if s.period else 'state'} | `{s.name}` | {s.size} | "
             f"{_unit(block, s.unit, 'state')} | starts at {_start(s)}; {s.doc} |" for s in block.states.values()]
    rows += [f"| random input, per {r.per} | `{r.name}` | {r.size} | {_unit(block, r.unit, 'random')} | `{r.dist}`; {r.doc} |"
             for r in block.randoms.values()]
    for p in block.params.values():
        bounds = _bounds(p)
        rows.append(f"| parameter ({p.group}) | `{p.name}` | {p.shape[0]}x{p.shape[1]} | {_unit(block, p.unit, 'param')} | "
                    f"init `{p.init}`{'; ' + bounds if bounds else ''}; {p.doc} |")
    return out + ["| kind | name | size | unit | notes |", "| --- | --- | --- | --- | --- |", *rows, ""]


def _bounds(decl) -> str:
    """">= 0", "<= 1", ">= 0, <= 1" for an input port's or a parameter's bounds ("" without)."""
    return ", ".join(b for b in (f">= {decl.lower:g}" if decl.lower is not None else "",
                                 f"<= {decl.upper:g}" if decl.upper is not None else "") if b)


def _types(library_only: bool) -> dict[str, type[Block]]:
    """The shipped block types (without loading plugins), or every registered one, by name."""
    if library_only:
        return {n: c for n, c in sorted(REGISTRY.builtins().items()) if c.__module__.startswith("motorblocks.blocks")}
    return dict(sorted(REGISTRY.items()))


def reference(library_only: bool = True) -> str:
    """The whole block reference, markdown (``library_only``: the shipped block types, not ones registered at run time)."""
    lines = ["# Block reference", "",
             "Generated from the block schemas by `motorblocks blocks --markdown` (do not edit by hand).",
             "A diagram names a block by its type (`type = \"CTRNN\"`); its options are keys of the block's table.",
             "Sizes of a typical instance follow from its options.",
             "Units are FMI/Modelica unit strings (`rad`, `m`, `s`, `1` for dimensionless); a connection between ports "
             "of different units is refused; an input of unit *any* meets every unit; a unit-transparent block's ports "
             "take the unit *of its inputs*.", ""]
    types = _types(library_only)
    lines += [f"- [{n}](#{n.lower()}): {c.summary}" for n, c in types.items()]
    lines.append("")
    for name, cls in types.items():
        lines += block_section(name, cls)
    return "\n".join(lines).rstrip() + "\n"


def summary_table() -> str:
    """One line per block type, for the terminal; a plugin's says which distribution it is from."""
    width = max(len(n) for n in REGISTRY)
    return "\n".join(f"{n:<{width}}  {REGISTRY[n].summary}{_from(n)}" for n in sorted(REGISTRY))


def _from(name: str) -> str:
    source = REGISTRY.source(name)
    return "" if source is None else f" (from {source})"
