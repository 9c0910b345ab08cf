"""Importing the deployment's stand-alone scripts (``deploy/``: not packages) as modules in tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

#: The repository root.
REPO = Path(__file__).resolve().parents[2]


def load_script(name: str, relative_path: str) -> ModuleType:
    """Import the script at ``REPO / relative_path`` as module ``name`` (registered in ``sys.modules``)."""
    path = REPO / relative_path
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
