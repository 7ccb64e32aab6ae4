"""The command line's notes and warnings, through ``logging`` (logger ``motorblocks``), on stderr: ``-q`` keeps the
warnings and drops the notes, ``-v`` adds debug messages.  Results go to stdout with print; errors are the CLI's."""
from __future__ import annotations

import logging
import sys

LOG = logging.getLogger("motorblocks")


class _Stderr(logging.Handler):
    """Writes each message to the sys.stderr of the moment (a test's capture, a redirected stream)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
        except Exception:  # noqa: BLE001  (logging's own convention: a handler never raises)
            self.handleError(record)


def configure(verbosity: int) -> None:
    """Level from ``-v`` (> 0: debug) and ``-q`` (< 0: warnings only); notes (info) shown by default."""
    if not any(isinstance(h, _Stderr) for h in LOG.handlers):
        handler = _Stderr()
        handler.setFormatter(logging.Formatter("%(message)s"))
        LOG.addHandler(handler)
        LOG.propagate = False
    LOG.setLevel(logging.DEBUG if verbosity > 0 else logging.WARNING if verbosity < 0 else logging.INFO)


def say(lines) -> None:
    """Notes and warnings, one per line: a line that starts with "warning:" is a warning, the rest notes."""
    for line in ([lines] if isinstance(lines, str) else lines):
        (LOG.warning if line.startswith("warning:") else LOG.info)(line)
