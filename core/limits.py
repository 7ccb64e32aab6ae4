"""Upper limits on every size, count and read a diagram can ask for, in one place.

Nothing in a diagram file may make the tool read for ever, allocate without
bound or recurse without bound: each size and count is checked against one of
the limits below, and the message names the limit and how to raise it.  The
numbers are generous (orders of magnitude above anything the thesis or the
shipped diagrams use) and only stop values that could never finish or fit.
Each can be raised for one process with the environment variable named
beside it (``MOTORBLOCKS_MAX_STEPS=50000000 motorblocks train ...``); a value
that is not a positive integer is ignored.

=====================  ==========  ==================================================
limit                  default     why
=====================  ==========  ==================================================
MAX_SIZE               100_000     one size: a block's ``n``, a port, a layer, a Gain,
                                   Sum, Mux or RandomSource size.  The thesis's nets
                                   have at most a few dozen units; an n x n weight
                                   matrix of 10^5 units would not fit in memory anyway
                                   (MAX_ELEMENTS stops it first).
MAX_ITEMS              10_000      entries of one list or table option (``sizes``,
                                   ``signs``, ``k``, ``links``, ``indices``, a table of
                                   ports): each entry becomes a port, a joint or a term.
MAX_LAYERS             1_000       ``layers`` of one MLP: the thesis uses 1-3; every
                                   layer nests the expression graph one level deeper.
MAX_ELEMENTS           1_000_000   numbers one composed diagram carries: state,
                                   parameter, random-input and port elements of all
                                   its blocks (includes counted).  10^6 doubles are
                                   8 MB per copy; the solvers keep several copies per
                                   step and the symbolic graph costs ~100 B/element.
                                   Also the element limit of a params .npz file.
MAX_BLOCKS             1_000       block tables in one diagram file.
MAX_BLOCKS_TOTAL       10_000      block instances in a whole composed diagram
                                   (every included file's blocks counted each time
                                   it is included); stops an exponential fan-out.
MAX_INCLUDES           1_000       sub-diagram files loaded for one diagram (each
                                   load parses and composes a file).
MAX_DEPTH              32          includes nested in includes (the library: 1).
MAX_STEPS              10_000_000  ``[experiment] steps``.  The thesis's longest window
                                   is 6000 steps; a trajectory keeps every state per
                                   step (8 B x states x steps: 10^7 steps of 10 states
                                   are 800 MB).
MAX_TIME               10^9        ``[experiment]`` stop time ``dt * steps`` (and so ``dt``), in time
                                   units.  The thesis's longest window is 60; a time
                                   that overflows (dt = 1e308) or a step of years
                                   makes no trajectory, only a NaN or a divergence.
MAX_EPOCHS             10_000_000  ``[training] epochs`` (and windows counted in epochs):
                                   the thesis trains for 10^3-10^4 epochs; the history
                                   keeps a row per epoch.
MAX_SAMPLES            10_000_000  ``samples`` of the sysid learner: one column of
                                   inputs and targets per sample.
MAX_PLOTS              100         ``[training] eval_inputs``: one evaluation and plot each.
MAX_NAME               100         characters of a name (diagram, block, input, output,
                                   port): names become run-directory and file names,
                                   whose parts the file system caps at 255 bytes.
MAX_PATH               1_024       characters of a path written in a diagram (include,
                                   ``load``); no part of it longer than 255 (NAME_MAX).
MAX_SEED               2^63 - 1    ``[training] seed`` (not a setting): written into run names.
MAX_DIAGRAM_BYTES      1_000_000   bytes of one diagram file (the largest shipped one
                                   is a few kB).
MAX_PARAMS_BYTES       100_000_000 bytes of one params .npz file, and of any array in it.
MAX_FMU_BYTES          100_000_000 bytes of one .fmu file (an imported block, a co-simulation
                                   block, ``cosim FMU``).  A motorblocks FMU is ~100 kB.
MAX_FMU_UNZIPPED       500_000_000 bytes of one FMU's members unzipped, summed as its
                                   archive declares them (checked before anything is
                                   extracted: a zip bomb is refused, nothing written).
MAX_FMU_FILES          10_000      members of one FMU archive.
MAX_FMU_XML_BYTES      50_000_000  bytes of one FMU's modelDescription.xml (checked before
                                   it is parsed; a motorblocks FMU writes ~250 B per
                                   variable, so MAX_FMU_VARIABLES of them fit).
MAX_FMU_VARIABLES      100_000     variables one model description declares (counted
                                   before it is parsed); every one becomes a Python
                                   object, an imported block's states and ports a port.
=====================  ==========  ==================================================
"""
from __future__ import annotations

import math
import os
import stat
from pathlib import Path

__all__ = ["LimitError", "over", "raise_hint", "name_problem", "path_problem", "check_file", "elements", "read_file", "shown", "Budget"]


def _limit(name: str, default: int) -> int:
    """``default``, or a positive integer from the environment variable ``MOTORBLOCKS_<name>``."""
    raw = os.environ.get(f"MOTORBLOCKS_{name}", "").strip().replace("_", "")
    return int(raw) if raw.isdigit() and int(raw) >= 1 else default


MAX_SIZE = _limit("MAX_SIZE", 100_000)
MAX_ITEMS = _limit("MAX_ITEMS", 10_000)
MAX_LAYERS = _limit("MAX_LAYERS", 1_000)
MAX_ELEMENTS = _limit("MAX_ELEMENTS", 1_000_000)
MAX_BLOCKS = _limit("MAX_BLOCKS", 1_000)
MAX_BLOCKS_TOTAL = _limit("MAX_BLOCKS_TOTAL", 10_000)
MAX_INCLUDES = _limit("MAX_INCLUDES", 1_000)
MAX_DEPTH = _limit("MAX_DEPTH", 32)
MAX_STEPS = _limit("MAX_STEPS", 10_000_000)
MAX_TIME = _limit("MAX_TIME", 1_000_000_000)
MAX_EPOCHS = _limit("MAX_EPOCHS", 10_000_000)
MAX_SAMPLES = _limit("MAX_SAMPLES", 10_000_000)
MAX_PLOTS = _limit("MAX_PLOTS", 100)
MAX_NAME = _limit("MAX_NAME", 100)
MAX_PATH = _limit("MAX_PATH", 1_024)
MAX_DIAGRAM_BYTES = _limit("MAX_DIAGRAM_BYTES", 1_000_000)
MAX_PARAMS_BYTES = _limit("MAX_PARAMS_BYTES", 100_000_000)
MAX_FMU_BYTES = _limit("MAX_FMU_BYTES", 100_000_000)
MAX_FMU_UNZIPPED = _limit("MAX_FMU_UNZIPPED", 500_000_000)
MAX_FMU_FILES = _limit("MAX_FMU_FILES", 10_000)
MAX_FMU_XML_BYTES = _limit("MAX_FMU_XML_BYTES", 50_000_000)
MAX_FMU_VARIABLES = _limit("MAX_FMU_VARIABLES", 100_000)
#: the file system's limit on one part of a path (POSIX NAME_MAX); not a setting
NAME_MAX = 255
#: a diagram's name names its runs' folder: at most this many bytes in UTF-8 (a name of 100 characters of another
#: script can be 400), NAME_MAX less room for what is appended to it in a file name ("<name>.fmu"); not a setting
NAME_BYTES = NAME_MAX - 55
#: a seed is written into file names (``-s<seed>``): at most 2^63 - 1, 19 digits
MAX_SEED = 2**63 - 1


class LimitError(ValueError):
    """A file or a value is refused by a limit (the message says which, and how to raise it)."""


def raise_hint(env: str) -> str:
    """How to raise the limit ``MAX_...`` named ``env``."""
    return f"raise it with the environment variable MOTORBLOCKS_{env}=N"


def over(what: str, found: int, limit: int, env: str | None = None) -> str:
    """'<what> is <found>, above the limit of <limit>; raise it with ...'."""
    tail = f"; {raise_hint(env)}" if env else ""
    return f"{what} is {found:_}, above the limit of {limit:_}{tail}"


def shown(text: str, n: int = 60) -> str:
    """``text`` cut to ``n`` characters for a message ('abc...(300 characters)')."""
    return text if len(text) <= n else f"{text[:n]}...({len(text)} characters)"


def name_problem(name: str) -> str | None:
    """Why ``name`` is too long for a name, else None."""
    if len(name) > MAX_NAME:
        return f"a name of {len(name)} characters, above the limit of {MAX_NAME}; {raise_hint('MAX_NAME')}"
    return None


def path_problem(text: str) -> str | None:
    """Why ``text`` cannot be a path to read, else None (too long, a part too long, a NUL)."""
    if "\0" in text:
        return "a path cannot hold a NUL character"
    if len(text) > MAX_PATH:
        return f"a path of {len(text)} characters, above the limit of {MAX_PATH}; {raise_hint('MAX_PATH')}"
    longest = max((len(part.encode("utf-8", "replace")) for part in text.replace("\\", "/").split("/")), default=0)
    if longest > NAME_MAX:
        return f"a path with a part of {longest} bytes; the file system allows at most {NAME_MAX} per part"
    return None


_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def check_file(path: str | Path, max_bytes: int, what: str, env: str) -> int:
    """The size of ``path`` if it is a regular file of at most ``max_bytes``.

    Looks with ``os.stat`` only (never opens, so a FIFO or a device cannot
    block): FileNotFoundError, IsADirectoryError, another OSError (the name
    too long, ...) or LimitError with the message to report."""
    st = os.stat(path)
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(21, "is a directory", str(path))
    if not stat.S_ISREG(st.st_mode):
        raise LimitError(f"expected a regular {what}, found {_kind(st.st_mode)}; it is not read")
    if st.st_size > max_bytes:
        raise LimitError(f"the {what} is {st.st_size:_} bytes, above the limit of {max_bytes:_} bytes; {raise_hint(env)}")
    return st.st_size


def read_file(path: str | Path, max_bytes: int, what: str, env: str) -> bytes:
    """The bytes of the regular file ``path`` (checked by ``check_file``), read without blocking
    and never more than ``max_bytes`` (a file that grows meanwhile is refused)."""
    check_file(path, max_bytes, what, env)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # replaced between the stat and the open
            raise LimitError(f"expected a regular {what}, found {_kind(os.fstat(fd).st_mode)}; it is not read")
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(max_bytes + 1)
    finally:
        os.close(fd)
    if len(raw) > max_bytes:
        raise LimitError(f"the {what} is larger than the limit of {max_bytes:_} bytes; {raise_hint(env)}")
    return raw


def elements(shape) -> int:
    """The number of elements of an array of ``shape`` (exact, however large)."""
    return math.prod(int(n) for n in shape)


class Budget:
    """What one composed diagram holds so far (includes counted), against the limits.

    Each method counts one more thing and returns the message to report when
    that goes over its limit, else None; the loader stops at the first."""

    def __init__(self) -> None:
        self.instances = self.includes = self.elements = 0

    def file(self, blocks: int) -> str | None:
        """One file of ``blocks`` block tables."""
        if blocks > MAX_BLOCKS:
            return over("the number of blocks in one file", blocks, MAX_BLOCKS, "MAX_BLOCKS")
        return None

    def instance(self) -> str | None:
        """One more block instance (a block or an include)."""
        self.instances += 1
        if self.instances > MAX_BLOCKS_TOTAL:
            return over("the number of block instances in the composed diagram (includes counted)",
                        self.instances, MAX_BLOCKS_TOTAL, "MAX_BLOCKS_TOTAL")
        return None

    def include(self, chain: list[str]) -> str | None:
        """One more included file, ``chain`` the names of the files from the top one to it."""
        self.includes += 1
        if len(chain) > MAX_DEPTH + 1:
            shown_chain = " -> ".join(chain if len(chain) <= 6 else chain[:3] + ["..."] + chain[-2:])
            return f"includes nested more than {MAX_DEPTH} deep ({shown_chain}); {raise_hint('MAX_DEPTH')}"
        if self.includes > MAX_INCLUDES:
            return over("the number of included diagrams loaded for this diagram (each include counted)",
                        self.includes, MAX_INCLUDES, "MAX_INCLUDES")
        return None

    def block(self, block) -> str | None:
        """The numbers ``block`` holds: its states, parameters, random inputs and ports."""
        ports = [*block.inputs.values(), *block.outputs.values(), *block.states.values(), *block.randoms.values()]
        sizes = {**{p.name: p.size for p in ports}, **{n: par.size for n, par in block.params.items()}}
        own = sum(p.size for p in ports) + sum(par.size for par in block.params.values())
        self.elements += own
        if self.elements <= MAX_ELEMENTS:
            return None
        kind = type(block).__name__
        big = max(sizes, key=sizes.get)
        what = (f"this {kind} holds {own:_} numbers in its states, parameters and ports (the largest, {big}, {sizes[big]:_})"
                if own > MAX_ELEMENTS else
                f"with this {kind} ({own:_} numbers), the diagram's blocks hold {self.elements:_} in their states, parameters and ports")
        return f"{what}, above the limit of {MAX_ELEMENTS:_} for one diagram; {raise_hint('MAX_ELEMENTS')}"
