"""Training checkpoints: written atomically, so a crash never leaves a torn one.

A checkpoint holds everything needed to continue a training exactly where it
stopped: parameters, optimiser state, the random generator's state, the
history so far, and a fingerprint of the diagram and settings, so that it is
never resumed into a different training.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from motorblocks.core.errors import SolverError


def fingerprint(*parts) -> str:
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def checkpoint_path(runs_dir: str | Path, name: str, seed: int) -> Path:
    return Path(runs_dir) / name / f".checkpoint-s{seed}.npz"


def save(path: Path, *, key: str, epoch: int, p: np.ndarray, initial: np.ndarray, history: np.ndarray,
         samples: dict[str, np.ndarray], rng: np.random.Generator, opt_state: dict[str, np.ndarray], seconds: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.part")
    arrays = {"p": p, "initial": initial, "history": history[:epoch], "epoch": np.array(epoch), "seconds": np.array(seconds),
              "key": np.frombuffer(key.encode(), dtype=np.uint8),
              "rng": np.frombuffer(json.dumps(rng.bit_generator.state).encode(), dtype=np.uint8)}
    arrays.update({f"sample:{k}": v[:epoch] for k, v in samples.items()})
    arrays.update({f"opt:{k}": np.asarray(v) for k, v in opt_state.items()})
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load(path: Path, key: str) -> dict:
    """The checkpoint at ``path`` if it belongs to this training (``key``); SolverError otherwise."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise SolverError(f"no checkpoint to resume at {path}; start without --resume") from None
    except (OSError, ValueError, EOFError) as e:
        raise SolverError(f"checkpoint {path} cannot be read ({type(e).__name__}); delete it to start afresh") from None
    found = bytes(data["key"]).decode()
    if found != key:
        raise SolverError(f"checkpoint {path} belongs to another training (a different diagram, settings, epochs or seed); "
                          f"delete it to start afresh, or resume with the settings it was made with")
    return {
        "epoch": int(data["epoch"]), "p": data["p"], "initial": data["initial"], "history": data["history"],
        "seconds": float(data["seconds"]), "rng": json.loads(bytes(data["rng"]).decode()),
        "samples": {k[7:]: v for k, v in data.items() if k.startswith("sample:")},
        "opt": {k[4:]: v for k, v in data.items() if k.startswith("opt:")},
    }
