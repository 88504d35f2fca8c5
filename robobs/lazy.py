"""Modules imported on first use: the Rerun SDK (about 0.5 s to import, with pyarrow) is
loaded by what records or reads a recording, not by ``robobs check``, ``robobs sweep`` or a
scenario error; the compiled kernels (numba, about 0.5 s to import) by the first controller
model from MuJoCo (``nominal.NominalModel``), not by a run of the closed form of (38).
"""

from __future__ import annotations

import importlib
import threading


class Module:
    """Stands for the module ``name``, imported (an ordinary ``import``, under Python's import
    lock, so threads, a failed first import and a user's own ``import rerun.blueprint`` behave
    as they always do) when one of its attributes is first read: ``rr = Module("rerun")``, then
    ``rr.RecordingStream``, ``rr.blueprint.Grid``."""

    def __init__(self, name: str):
        self._name, self._module, self._lock = name, None, threading.Lock()

    def load(self):
        """The module itself, imported now if it is not yet."""
        if self._module is None:
            with self._lock:
                if self._module is None:
                    self._module = importlib.import_module(self._name)
        return self._module

    def __getattr__(self, attr: str):
        return getattr(self.load(), attr)


#: the Rerun SDK
rerun = Module("rerun")
#: the MuJoCo-model controller's compiled arithmetic (``robobs.kernels``, numba)
kernels = Module("robobs.kernels")
