"""``spfc_core`` must not import Qt, pyvista or vtk (checked in a clean interpreter)."""

from __future__ import annotations

import json
import subprocess
import sys

FORBIDDEN = ("PySide6", "PyQt5", "PyQt6", "shiboken6", "pyvista", "vtk", "vtkmodules", "pyvistaqt")

_SCRIPT = """
import importlib, json, pkgutil, sys
import spfc_core
names = ["spfc_core"]
for info in pkgutil.walk_packages(spfc_core.__path__, prefix="spfc_core."):
    importlib.import_module(info.name)
    names.append(info.name)
forbidden = %r
loaded = sorted(m for m in sys.modules if m.split(".")[0] in forbidden)
print(json.dumps({"imported": names, "forbidden_loaded": loaded}))
"""


def test_core_imports_no_gui_stack() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", _SCRIPT % (FORBIDDEN,)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "spfc_core.mesh" in result["imported"]
    assert result["forbidden_loaded"] == [], (
        f"spfc_core pulled in GUI modules: {result['forbidden_loaded']}"
    )
