"""python-can's MF4 support without its start-up cost in every bench process.

``import can`` imports ``can.io.mf4``, which imports asammdf (and with it pandas) whenever it is
installed: about 0.4 s of a bench process's 0.8 s start on this machine, paid by every node and
every ``bench get``/``set``/``status`` although only a .mf4 recording needs it. The bench's entry
points (the ``bench`` command and the three node mains) call :func:`install` before their heavy
imports; from then on ``can.io.mf4`` is first run with asammdf hidden (python-can then takes its
own "asammdf not installed" branch). :func:`enable` runs ``can.io.mf4`` again with asammdf
visible; the bench calls it before it opens a .mf4 file (bench.runtime.logs for reading,
bench.rig.recorder for writing). The module's classes read asammdf from the module's globals
when they are used, so the classes python-can registered at import (can.Logger's and
can.LogReader's tables) work after the second run.

A process that imports the bench as a library is not affected (only the entry points install
this), nor one that had imported python-can before :func:`install`.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["enable", "enable_for", "install", "installed"]

_MODULE = "can.io.mf4"
_HIDDEN = "asammdf"


class _State:
    deferred = False


def _run_hidden(loader: importlib.abc.Loader, module: ModuleType) -> None:
    """Run the module with ``import asammdf`` raising ImportError (a None in sys.modules)."""
    if _HIDDEN in sys.modules:  # already imported by someone else: nothing to save
        loader.exec_module(module)
        return
    sys.modules[_HIDDEN] = None  # type: ignore[assignment]
    try:
        loader.exec_module(module)
    finally:
        if _HIDDEN in sys.modules and sys.modules[_HIDDEN] is None:
            del sys.modules[_HIDDEN]


class _HidingLoader(importlib.abc.Loader):
    """can.io.mf4's own loader, run with asammdf hidden while the deferral holds."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        if _State.deferred:
            _run_hidden(self._loader, module)
        else:
            self._loader.exec_module(module)

    def __getattr__(self, name: str) -> Any:  # get_source, get_filename, ...: the real loader's
        return getattr(self._loader, name)


class _Finder(importlib.abc.MetaPathFinder):
    """Finds can.io.mf4 as the path finder does and wraps its loader."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != _MODULE:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        if spec is not None and spec.loader is not None:
            spec.loader = _HidingLoader(spec.loader)
        return spec


def installed() -> bool:
    """Whether this process defers asammdf (install ran before python-can was imported)."""
    return any(isinstance(f, _Finder) for f in sys.meta_path)


def install() -> None:
    """Defer asammdf in this process; call it before python-can is imported. No effect when
    python-can's MF4 module is already imported, or once installed."""
    if _MODULE in sys.modules or installed():
        return
    _State.deferred = True
    sys.meta_path.insert(0, _Finder())


def enable_for(path: str | Path) -> None:
    """:func:`enable` when ``path`` names a .mf4 file (also .MF4, and .mf4 before another
    suffix); nothing otherwise."""
    if ".mf4" in (s.lower() for s in Path(path).suffixes):
        enable()


def enable() -> None:
    """python-can's MF4 reader and writer as without the deferral: when can.io.mf4 ran with
    asammdf hidden and asammdf is installed, run it again (importlib.reload) with it visible."""
    _State.deferred = False
    module = sys.modules.get(_MODULE)
    if module is None or getattr(module, "asammdf", None) is not None:
        return
    if importlib.util.find_spec(_HIDDEN) is None:
        return  # not installed: python-can's own message says so when the file is opened
    importlib.reload(module)
