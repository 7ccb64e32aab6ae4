"""Package discovery for motorblocks; everything else is in pyproject.toml.

The source tree keeps the subpackages of ``motorblocks`` as top-level folders (core/, blocks/, ...), mapped into the
``motorblocks.*`` namespace. A static ``packages`` list in pyproject.toml has to name every nested package too, and
once missed seven of them (a non-editable install could not import ``motorblocks.solvers.integrators``), so the list is
computed here: every folder below a mapped folder that holds an ``__init__.py`` is a package.
tests/test_packaging.py checks this against the tree and against a built wheel.
"""
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent

# package name -> its folder, relative to this file
FOLDERS = {
    "motorblocks": "motorblocks",
    "motorblocks.core": "core",
    "motorblocks.blocks": "blocks",
    "motorblocks.diagrams": "diagrams",
    "motorblocks.solvers": "solvers",
    "motorblocks.fmus": "fmus",
    "motorblocks.reports": "reports",
    "motorblocks.experiments": "experiments",
}

# the non-Python files the package reads at run time: the diagram library (diagrams/_store.py) and the C sources the
# FMU builder copies (fmus/_build.py); globs relative to the package's folder
PACKAGE_DATA = {
    "motorblocks.diagrams": ["library/**/*.toml", "library/**/*.md", "library/**/*.csv"],
    "motorblocks.fmus": ["c/*.c", "c/*.h"],
}


def discover(root: Path = HERE) -> tuple[list[str], dict[str, str]]:
    """(packages, package_dir): each mapped folder and every package below it, named ``motorblocks.…``."""
    packages, package_dir = [], {}
    for name, folder in FOLDERS.items():
        package_dir[name] = folder
        packages.append(name)
        packages += [f"{name}.{sub}" for sub in find_packages(str(root / folder))]
    return packages, package_dir


if __name__ == "__main__":
    packages, package_dir = discover()
    setup(packages=packages, package_dir=package_dir, package_data=PACKAGE_DATA)
