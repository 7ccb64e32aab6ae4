"""A full disk loses nothing: one clear message, no partial checkpoint, run or CSV left behind.

Runs on a tiny tmpfs, which needs root (mount); skipped otherwise."""
from __future__ import annotations

import os
import subprocess

import pytest

from motorblocks.cli import main


@pytest.fixture
def tiny(tmp_path):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    st = os.statvfs(mnt)  # leave 24 KiB: enough for a checkpoint, not for a run's plots
    (mnt / "filler").write_bytes(b"\0" * max(0, st.f_bavail * st.f_frsize - 24 * 1024))
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def _leftovers(root):
    return [p for p in root.rglob("*") if p.name != "filler" and (".part" in p.name or ".partial" in str(p))]


def test_a_training_on_a_full_disk_says_so_and_leaves_nothing_partial(tiny, capsys):
    # 24 KiB free: the checkpoint fits, the run's plots do not
    rc = main(["train", "single_oscillation", "--runs", str(tiny), "--epochs", "30", "--no-progress",
               "--set", "experiment.steps=40", "--checkpoint-every", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "No space left on device" in err and ("nothing was kept" in err or "nothing partial" in err), err
    assert _leftovers(tiny) == []
    assert not [p for p in (tiny / "single_oscillation").glob("*-s0") if p.is_dir()]


def test_a_simulation_on_a_full_disk_says_so_and_leaves_nothing(tiny, capsys):
    rc = main(["simulate", "vf_single", "--runs", str(tiny)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "No space left on device" in err, err
    assert _leftovers(tiny) == [] and not list((tiny / "vf_single").glob("*-sim"))
