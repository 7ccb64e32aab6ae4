"""What the command line's options share: ``NAME=NUMBER`` items and the co-simulation's defaults (read by the
parser in ``cli.py`` and by the commands that run)."""
from __future__ import annotations

import math

from motorblocks.core.errors import MotorblocksError

#: ``cosim`` of an FMU without a motorblocks record of its run: stop time and step (seconds)
COSIM_STOP, COSIM_STEP = 30.0, 0.01
#: the most steps ``cosim`` runs unless ``--max-steps`` says more
MAX_COSIM_STEPS = 10_000_000


def named_values(items: list[str], flag: str) -> dict[str, float]:
    """``NAME=NUMBER`` items of option ``flag`` (``--input I=0.5``) by name; a malformed or non-finite one is a
    MotorblocksError that shows the form."""
    out = {}
    for item in items:
        name, sep, val = item.partition("=")
        try:
            out[name.strip()] = float(val)
        except ValueError:
            raise MotorblocksError(f"{flag} {item!r}: expected NAME=NUMBER, e.g. {flag} I=0.5") from None
        if not sep or not name.strip():
            raise MotorblocksError(f"{flag} {item!r}: expected NAME=NUMBER, e.g. {flag} I=0.5")
        if not math.isfinite(out[name.strip()]):
            raise MotorblocksError(f"{flag} {item!r}: expected a finite number after '=', found {val.strip()!r} "
                                   f"(NaN and infinities are not values), e.g. {flag} I=0.5")
    return out
