"""Training checkpoints: written atomically, so a crash never leaves a torn one.

A checkpoint holds everything needed to continue a training exactly where it
stopped: named arrays (parameters, optimiser and learner state, the history
so far), the state of every random generator, and a fingerprint of the
diagram and settings, so that it is never resumed into a different training.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from motorblocks.core.errors import SolverError


def fingerprint(*parts) -> str:
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def save(path: Path, *, key: str, epoch: int, seconds: float, rngs: Sequence[np.random.Generator],
         arrays: dict[str, np.ndarray]) -> None:
    """Write the checkpoint beside ``path`` and rename it into place (atomic on POSIX)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SolverError(f"cannot write the checkpoint {path}: {e.strerror or e}") from None
    tmp = path.with_name(path.name + f".{os.getpid()}.part")
    states = [r.bit_generator.state for r in rngs]
    data = {f"a:{k}": np.asarray(v) for k, v in arrays.items()}
    data.update({"epoch": np.array(epoch), "seconds": np.array(seconds),
                 "key": np.frombuffer(key.encode(), dtype=np.uint8),
                 "rngs": np.frombuffer(json.dumps(states).encode(), dtype=np.uint8)})
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError):
            kept = "the previous checkpoint is kept" if path.exists() else "no checkpoint was written"
            raise SolverError(f"cannot write the checkpoint {path}: {e.strerror or e}; {kept}, nothing partial "
                              "is left (free some space, or train without --checkpoint-every)") from None
        raise


def load(path: Path, key: str) -> dict:
    """The checkpoint at ``path`` if it belongs to this training (``key``); SolverError otherwise."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        found = bytes(data["key"]).decode()
        rngs = json.loads(bytes(data["rngs"]).decode())
        epoch, seconds = int(data["epoch"]), float(data["seconds"])
    except FileNotFoundError:
        raise SolverError(f"no checkpoint to resume at {path}; start without --resume") from None
    except (OSError, ValueError, EOFError, KeyError, UnicodeDecodeError) as e:
        raise SolverError(f"checkpoint {path} cannot be read ({type(e).__name__}); delete it to start afresh") from None
    if found != key:
        raise SolverError(f"checkpoint {path} belongs to another training (a different diagram, settings, epochs or seed); "
                          f"delete it to start afresh, or resume with the settings it was made with")
    return {"epoch": epoch, "seconds": seconds, "rngs": rngs,
            "arrays": {k[2:]: v for k, v in data.items() if k.startswith("a:")}}
