"""Packaging: a non-editable install holds every package and every data file the code reads.

An editable install imports straight from the tree, so it hides a package missing from the package list; a
wheel once lacked seven subpackages (motorblocks.solvers.integrators, ...) and 'motorblocks check --list' failed
after 'pip install .'. The static checks compare setup.py's discovery with the tree; the wheel check builds the
wheel from a copy of the tree and looks inside it.
"""
import glob
import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _setup_module():
    spec = importlib.util.spec_from_file_location("_motorblocks_setup", ROOT / "setup.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # setup() itself runs only under __main__
    return mod


SETUP = _setup_module()


def _walk(folder: Path):
    for here, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__" and not d.startswith("."))
        yield Path(here), files


def _tree_packages() -> dict[str, Path]:
    """Every package in the tree (a folder with __init__.py under a mapped folder), by its dotted name."""
    found = {}
    for name, folder in SETUP.FOLDERS.items():
        top = ROOT / folder
        for here, files in _walk(top):
            if "__init__.py" in files:
                rel = here.relative_to(top).parts
                found[".".join((name, *rel))] = here
    return found


def _data_files(package: str) -> list[Path]:
    """The non-Python files of a package that the code reads at run time: all files in its data folders."""
    top = ROOT / SETUP.FOLDERS[package]
    folders = {pattern.split("/")[0] for pattern in SETUP.PACKAGE_DATA[package]}
    return sorted(here / n for f in folders for here, files in _walk(top / f) for n in files
                  if not n.endswith((".pyc", "~")))


def _globbed(package: str) -> set[Path]:
    """The files the package-data globs match, expanded as setuptools does (glob, recursive)."""
    top = ROOT / SETUP.FOLDERS[package]
    return {Path(p) for pat in SETUP.PACKAGE_DATA[package] for p in glob.glob(str(top / pat), recursive=True)
            if Path(p).is_file()}


def test_every_package_in_the_tree_is_discovered():
    packages, package_dir = SETUP.discover()
    tree = _tree_packages()
    assert "motorblocks.solvers.kernels.matrix" in tree and "motorblocks.fmus.exporters" in tree
    assert sorted(set(tree) - set(packages)) == []
    assert sorted(set(packages) - set(tree)) == []
    assert len(packages) == len(set(packages))
    assert package_dir == SETUP.FOLDERS


def test_no_python_folder_without_init():
    """A folder of modules without __init__.py imports from the tree (a namespace package) but is not discovered."""
    bare = [here.relative_to(ROOT).as_posix() for folder in SETUP.FOLDERS.values() for here, files in _walk(ROOT / folder)
            if "__init__.py" not in files and any(n.endswith(".py") for n in files)]
    assert bare == [], "add an __init__.py to these folders, or the wheel leaves them out"


def test_pyproject_leaves_the_package_lists_to_setup_py():
    """pyproject.toml's [tool.setuptools] lists would override setup.py's discovery, as the old static list did."""
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text()).get("tool", {}).get("setuptools", {})
    assert not {"packages", "package-dir", "package-data"} & set(tool)


def test_package_data_covers_the_library_and_the_c_sources():
    assert set(SETUP.PACKAGE_DATA) == {"motorblocks.diagrams", "motorblocks.fmus"}
    library = _data_files("motorblocks.diagrams")
    assert len([p for p in library if p.suffix == ".toml"]) == len(list((ROOT / "diagrams" / "library").rglob("*.toml")))
    assert len(library) >= 50
    assert {p.name for p in _data_files("motorblocks.fmus")} >= {"fmi2_model.c", "fmi3_model.c", "mb_core.h"}
    missed = [p.relative_to(ROOT).as_posix() for pkg in SETUP.PACKAGE_DATA for p in _data_files(pkg)
              if p not in _globbed(pkg)]
    assert missed == [], "these files are read at run time but no package-data glob in setup.py ships them"


def _expected_members() -> set[str]:
    """Wheel members: every .py file of every package, and every data file."""
    want = set()
    for name, here in _tree_packages().items():
        for f in here.iterdir():
            if f.suffix == ".py":
                want.add("/".join((*name.split("."), f.name)))
    for pkg in SETUP.PACKAGE_DATA:
        top = ROOT / SETUP.FOLDERS[pkg]
        for p in _data_files(pkg):
            want.add("/".join((*pkg.split("."), *p.relative_to(top).parts)))
    return want


def _can_build_without_isolation() -> bool:
    """setuptools builds wheels itself from 70.1 on; before that it needs the wheel package."""
    if importlib.util.find_spec("wheel") is not None:
        return True
    try:
        major, minor = (int(x) for x in metadata.version("setuptools").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return False
    return (major, minor) >= (70, 1)


def test_the_wheel_holds_every_package_and_data_file(tmp_path):
    """Build the wheel from a copy of the tree (no build/ or egg-info left in, or taken from, the tree)."""
    src = tmp_path / "src"
    src.mkdir()
    for f in ("setup.py", "pyproject.toml", "README.md"):
        shutil.copy2(ROOT / f, src / f)
    for folder in SETUP.FOLDERS.values():
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    cmd = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"), str(src)]
    if _can_build_without_isolation():
        cmd.insert(4, "--no-build-isolation")  # fast and offline; else pip fetches setuptools into an isolated env
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    (wheel,) = (tmp_path / "dist").glob("motorblocks-*.whl")
    members = set(zipfile.ZipFile(wheel).namelist())
    want = _expected_members()
    assert "motorblocks/solvers/kernels/matrix/__init__.py" in want
    assert sorted(want - members) == []
    assert any(m.startswith("motorblocks/diagrams/library/ch4/") and m.endswith(".toml") for m in members)


def _fresh_venv(root: Path) -> Path:
    """A new venv outside the tree whose own site-packages will hold the wheel; the dependencies (casadi, fmpy,
    ...) come from this interpreter's site-packages through a path file, which adds the folder but runs none of
    its .pth files, so the tree's editable install stays invisible.  Returns its python."""
    import sysconfig
    import venv

    venv.EnvBuilder(with_pip=False).create(root)
    py = root / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site, "motorblocks_test_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    return py


def _run_installed(env: Path, cwd: Path, *argv: str) -> subprocess.CompletedProcess:
    """The ``motorblocks`` console script of the venv ``env``, from ``cwd``."""
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(env / "bin" / "motorblocks"), *argv], capture_output=True, text=True, timeout=600,
                          cwd=cwd, env=clean)


def test_the_installed_wheel_runs_from_an_empty_directory(tmp_path):
    """The user's path after 'pip install .': a fresh venv outside the tree, the wheel installed non-editable;
    its console script lists the library, trains a shipped diagram briefly and exports it, from an empty folder."""
    test_the_wheel_holds_every_package_and_data_file(tmp_path)
    (wheel,) = (tmp_path / "dist").glob("motorblocks-*.whl")
    env = tmp_path / "venv"
    py = _fresh_venv(env)
    res = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                          "--no-index", str(wheel)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    where = subprocess.run([str(py), "-c", "import motorblocks; print(motorblocks.__file__)"], capture_output=True,
                           text=True, cwd=tmp_path)
    assert where.returncode == 0 and where.stdout.startswith(str(env)), where.stdout + where.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    listed = _run_installed(env, empty, "check", "--list")
    assert listed.returncode == 0, listed.stdout + listed.stderr
    assert "ch4/cpg_mean" in listed.stdout and "ch6/gait_srv" in listed.stdout
    trained = _run_installed(env, empty, "train", "ch4/cpg_mean", "--epochs", "3", "--no-progress", "--runs", "runs")
    assert trained.returncode == 0, trained.stdout + trained.stderr
    (run,) = (empty / "runs" / "cpg_mean").glob("*-s*")
    assert (run / "params.npz").is_file()
    exported = _run_installed(env, empty, "export", "ch4/cpg_mean", "--run", str(run), "--out", "cpg.fmu",
                              "--set", 'diagram.outputs={ y1 = "cpg.x[4]" }')
    assert exported.returncode == 0, exported.stdout + exported.stderr
    assert zipfile.is_zipfile(empty / "cpg.fmu")
