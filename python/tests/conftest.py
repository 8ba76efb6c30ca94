"""Fixtures of the Python package's tests: procedural masks, the voxsphere executable, a store
written by the command line, and ../shared/data (tests that need it skip when it is absent)."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

SOURCE_DIR = Path(__file__).resolve().parents[2]


def ellipsoid_mask(shape, centre, axes):
    """Voxels whose centre (integer index) lies in the ellipsoid with these semi-axes (voxels)."""
    i, j, k = np.ogrid[: shape[0], : shape[1], : shape[2]]
    r = sum(((g - c) / a) ** 2 for g, c, a in zip((i, j, k), centre, axes))
    return r <= 1.0


def torus_mask(shape=(40, 40, 16), major=12.0, minor=5.0):
    """A solid torus around axis 2 (genus 1)."""
    c = [(n - 1) / 2 for n in shape]
    i, j, k = np.ogrid[: shape[0], : shape[1], : shape[2]]
    ring = np.sqrt((i - c[0]) ** 2 + (j - c[1]) ** 2) - major
    return ring**2 + (k - c[2]) ** 2 <= minor**2


@pytest.fixture(scope="session")
def binary():
    """The voxsphere executable of this build (ctest sets VOXSPHERE_BINARY)."""
    path = os.environ.get("VOXSPHERE_BINARY") or shutil.which("voxsphere") or \
        str(SOURCE_DIR / "build" / "voxsphere")
    if not Path(path).is_file():
        pytest.skip(f"voxsphere executable not found ({path})")
    return path


def cli(binary, *args, check=True):
    """Runs the executable; returns the completed process (stdout, stderr as text)."""
    p = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
    if check and p.returncode not in (0, 3):
        raise AssertionError(f"voxsphere {' '.join(map(str, args))}: exit {p.returncode}\n"
                             f"{p.stderr}")
    return p


def inspect_json(binary, store):
    """`voxsphere inspect STORE --json`: {id: row}."""
    out = cli(binary, "inspect", store, "--json").stdout
    rows = [json.loads(line) for line in out.splitlines() if line.strip()]
    return {r["id"]: r for r in rows}


@pytest.fixture(scope="session")
def demo_store(binary, tmp_path_factory):
    """`voxsphere demo`: the phantoms as NIfTI files and the store the command line wrote."""
    out = tmp_path_factory.mktemp("demo")
    cli(binary, "demo", "--out", out, "--no-report", "--threads", "2", "--quiet")
    return out / "demo.h5", out / "phantoms"


@pytest.fixture(scope="session")
def shared_data():
    """../shared/data (VOXSPHERE_SHARED_DATA), or a skip."""
    path = Path(os.environ.get("VOXSPHERE_SHARED_DATA", SOURCE_DIR.parent / "shared" / "data"))
    if not path.is_dir():
        pytest.skip(f"{path} is absent")
    return path
