"""Where numba keeps its compiled-function cache: a user cache folder, never the package.

numba's default puts ``*.nbi`` / ``*.nbc`` files into ``spfc_core/__pycache__`` beside the
sources. In an installed package that folder is not in pip's RECORD, so it survives an uninstall
and then shadows a later editable install as an empty namespace package. This module runs before
any numba import of ours and points ``NUMBA_CACHE_DIR`` at the platform's user cache folder
(``platformdirs``), unless the user has set it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import platformdirs

ENV_VAR = "NUMBA_CACHE_DIR"


def default_cache_dir() -> Path:
    """The user cache folder for numba (``<user cache>/spfc/numba``), or a temporary one."""
    candidate = Path(platformdirs.user_cache_dir("spfc", appauthor=False)) / "numba"
    try:
        candidate.mkdir(parents=True, exist_ok=True)
        if os.access(candidate, os.W_OK):
            return candidate
    except OSError:
        pass
    user = os.getuid() if hasattr(os, "getuid") else "user"
    fallback = Path(tempfile.gettempdir()) / f"spfc-numba-{user}"
    fallback.mkdir(parents=True, exist_ok=True)
    return fallback


def configure() -> str:
    """Set ``NUMBA_CACHE_DIR`` (unless already set) and return the folder numba will use."""
    folder = os.environ.get(ENV_VAR) or str(default_cache_dir())
    os.environ[ENV_VAR] = folder
    numba_config = sys.modules.get("numba.core.config")
    if numba_config is not None:  # numba was imported before us: its config has read the env
        numba_config.CACHE_DIR = folder
    return folder
