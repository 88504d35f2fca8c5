"""Modules imported on first use: the Rerun SDK (about 0.5 s to import, with pyarrow) is
loaded by what records or reads a recording, not by ``robobs check``, ``robobs sweep`` or a
scenario error.
"""

from __future__ import annotations

import importlib.util
import sys


def module(name: str):
    """The top-level module ``name``, its code run when one of its attributes is first read
    (``importlib.util.LazyLoader``; a module imported already is returned as it is). Its
    submodules are its attributes: ``rr.blueprint``, not a lazy ``rerun.blueprint``."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    lazy = importlib.util.module_from_spec(spec)
    sys.modules[name] = lazy
    loader.exec_module(lazy)
    return lazy
