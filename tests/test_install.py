"""The installed programs work from any folder, and numba never writes into the package.

The README's install sequence (``pip install .``, a run that JIT-compiles, then
``pip install -e ".[test]"``) used to leave numba's cache in the installed package folder,
which then shadowed the editable install as an empty namespace package. ``.ci/run`` replays the
whole sequence in a fresh venv; these tests check the two mechanisms in the current environment.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

import spfc_core

PACKAGE_DIR = Path(spfc_core.__file__).resolve().parent

_JIT_SCRIPT = """
import json, sys
import numpy as np, trimesh
import numba
import spfc_core
from spfc_core.descriptors import shot
m = trimesh.creation.icosphere(subdivisions=2)
s = spfc_core.Shape.from_arrays(m.vertices, m.faces, name="sphere")
d = shot(s, radius=0.6)
print(json.dumps({"cache_dir": numba.config.CACHE_DIR, "rows": int(d.shape[0])}))
"""


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(extra)
    return env


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="XDG cache folders are Linux's")
def test_numba_cache_goes_to_the_user_cache_folder(tmp_path: Path) -> None:
    started = time.time() - 1.0
    env = _clean_env(XDG_CACHE_HOME=str(tmp_path / "cache"), NUMBA_DISABLE_JIT="0")
    proc = subprocess.run(
        [sys.executable, "-c", _JIT_SCRIPT],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    expected = tmp_path / "cache" / "spfc" / "numba"
    assert Path(info["cache_dir"]) == expected
    assert info["rows"] == 162
    written = list(expected.rglob("*.nbi"))
    assert written, f"numba wrote no cache index under {expected}"
    in_package = [p for p in PACKAGE_DIR.rglob("*.nb[ic]") if p.stat().st_mtime >= started]
    assert in_package == [], f"numba wrote into the package: {in_package}"


def test_user_cache_dir_setting_is_kept(tmp_path: Path) -> None:
    env = _clean_env(NUMBA_CACHE_DIR=str(tmp_path / "mine"))
    proc = subprocess.run(
        [sys.executable, "-c", "import spfc_core, numba; print(numba.config.CACHE_DIR)"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(tmp_path / "mine")


def _script(name: str) -> str:
    found = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if found is None:
        pytest.skip(f"console script {name!r} is not installed (pip install -e .)")
    return found


@pytest.mark.parametrize("name", ["spfc", "spfc-gui"])
def test_console_scripts_run_from_another_folder(name: str, tmp_path: Path) -> None:
    proc = subprocess.run(
        [_script(name), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=_clean_env(),
    )
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def test_installed_package_resolves_to_real_files(tmp_path: Path) -> None:
    script = "import spfc_core, spfc_gui; print(spfc_core.__file__); print(spfc_core.__version__)"
    proc = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=_clean_env(),
    )
    assert proc.returncode == 0, proc.stderr
    file_line, version = proc.stdout.strip().splitlines()[-2:]
    assert file_line != "None", "spfc_core imports as a namespace package (a stray __pycache__?)"
    assert version == spfc_core.__version__
