"""Where a result came from: the versions of Python and of the packages a run depends on, the commit of a source
checkout of motorblocks, and the CPU it ran on.  Recorded in every run's metadata (``versions``), shown by
``motorblocks --version``."""
from __future__ import annotations

import platform
import subprocess
from functools import lru_cache
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@lru_cache(maxsize=1)
def source_commit() -> str | None:
    """The commit of the git checkout the motorblocks package runs from (short hash, ``+dirty`` with changes to
    tracked files), or None for an installed wheel or a tree without git."""
    here = Path(__file__).resolve().parent.parent
    if not (here / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], capture_output=True, text=True, timeout=5,
                              cwd=here)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=10, cwd=here)
        return head.stdout.strip() + ("+dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on, the source commit where there is one, and the
    CPU."""
    from importlib import metadata  # here, not at the top: most commands never ask

    out = {"python": platform.python_version()}
    for pkg in ("motorblocks", "casadi", "numpy", "scipy", "matplotlib", "fmpy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    commit = source_commit()
    if commit:
        out["motorblocks_commit"] = commit
    out["cpu"] = f"{cpu_model()} ({platform.machine()})"
    return out
