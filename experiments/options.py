"""What a study's options are (``Size``, ``Choice``, ``Value``) and what a study runs with (``Config``): the
declarations ``Study.make_config`` checks and the CLI (``motorblocks/reproduce.py``) turns into options."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable


@dataclass(frozen=True)
class Size:
    """One size of a study: our default, the thesis's value (``--full``), what it counts, and its least value."""

    default: int
    thesis: int
    doc: str
    minimum: int = 1


@dataclass(frozen=True)
class Choice:
    """A named option with a fixed set of values."""

    default: str
    values: tuple[str, ...]
    doc: str


@dataclass(frozen=True)
class Value:
    """An option that is neither a count nor a choice: its default, what it is, its type (``bool``: a flag), and a
    check (the error text, or None)."""

    default: Any
    doc: str
    type: Callable = float
    check: Callable[[Any], str | None] | None = None


def above(bound: float) -> Callable[[Any], str | None]:
    """A ``Value`` check: numbers greater than ``bound``."""
    return lambda x: None if x > bound else f"expected a number > {bound:g}"


@dataclass
class Config:
    """What a study runs with: every size and choice by name, the first seed, the protocol, where to write."""

    values: dict[str, Any]
    seed: int = 0
    protocol: str = ""
    full: bool = False
    runs: Path = Path("runs")
    report: Path | None = None
    progress: bool = True
    #: where independent jobs run (a study with ``jobs = True``): local processes, or a Dask scheduler's address
    workers: int | None = None
    scheduler: str | None = None

    def __getitem__(self, name: str):
        return self.values[name]

    def describe(self) -> dict:
        return {**self.values, "seed": self.seed, **({"protocol": self.protocol} if self.protocol else {}),
                "full": self.full}


# -- protocols: overrides as nested dicts ------------------------------------------------------------------


def optimizer(table: dict) -> dict:
    """The overrides that set ``[training] optimizer`` to ``table`` whole."""
    from motorblocks.diagrams.overrides import Replace

    return {"training": {"optimizer": Replace(table)}}


def sgd(weight: float, time_constant: float) -> dict:
    """Plain gradient descent at the thesis's rates per group (``[training] optimizer`` whole)."""
    return optimizer({"type": "sgd", "lr": {"weight": weight, "time_constant": time_constant}})


def table(text: str) -> dict | None:
    """The TOML inline table ``text`` (a protocol's optimizer as the CLI takes it), or None if it is not one."""
    import tomllib

    try:
        v = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return None
    return v if isinstance(v, dict) else None


def check_table(text: str) -> str | None:
    """A ``Value`` check: None, or what a valid optimizer table looks like."""
    return None if table(text) else 'expected a TOML table such as { type = "adam", lr = 0.01 }'


def steps(n: int) -> dict:
    return {"experiment": {"steps": n}}


def window(n: int, task: bool = False, shipped: int = 3000) -> dict:
    """``--steps``: nothing at the diagrams' own ``shipped`` samples, else the window of ``n`` samples (of 0.01 s)
    and, with ``task``, the task's idea of it (a task timed on its window: the button tasks)."""
    if n == shipped:
        return {}
    return {**steps(n), **({"blocks": {"task": {"window": float(f"{n * 0.01:g}")}}} if task else {})}
