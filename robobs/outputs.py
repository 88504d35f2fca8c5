"""Writing output files so that no command destroys data.

Every file robobs writes (a recording, a CSV, a figure) is written first to ``OUT.partial``
beside its final path ``OUT`` and renamed onto ``OUT`` (``os.replace``, atomic on one file
system) only once it is whole, so ``OUT`` only ever holds a finished file. A writer that is
killed leaves ``OUT.partial``, at a name its user can find.

``OUT.partial`` is held under an exclusive ``flock`` by the one process that writes it, and a
second writer of the same ``OUT`` is refused (``RecordingError``) instead of writing into the
same file: one known name for a killed run's leftover, and no corrupt file when two commands
are given the same output. The kernel drops the lock when its process dies, so a leftover
never blocks the next run.

``check_output`` refuses an output with the wrong suffix, a directory, or one of the command's
own inputs (after resolving symlinks; hard links too). ``default_output`` names the default
output of a run with ``--set`` overrides after them, so it does not replace the run without.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

try:
    import fcntl
except ImportError:            # not on Windows: there one writer is not enforced
    fcntl = None


class RecordingError(ValueError):
    """A recording (or another output) cannot be written or read. The message is one line."""


PARTIAL = ".partial"

#: characters kept as they are in a default output name (others become "_", and a hash is added)
_SAFE = re.compile(r"[^A-Za-z0-9._=,@+\-\[\]]")
#: longest readable override tail of a default name before it is cut and a hash added
MAX_TAIL = 80


def partial_path(out: str | Path) -> Path:
    """Where ``out`` is written until it is whole: ``OUT.partial``."""
    out = Path(out)
    return out.with_name(out.name + PARTIAL)


def check_output(out: Path, suffix: str, what: str, inputs=()) -> None:
    """Refuse (``RecordingError``) an ``out`` that does not end in ``suffix``, is a directory,
    or is the same file as one of ``inputs``."""
    if out.suffix.lower() != suffix:
        raise RecordingError(f"{out}: {what} must be a {suffix} file")
    if out.is_dir():
        raise RecordingError(f"{out}: is a directory; {what} must be a {suffix} file")
    for source in inputs:
        if source is not None and _same_file(out, Path(source)):
            raise RecordingError(f"{out}: is {source}, an input of this command; writing "
                                 f"{what} there would destroy it")


def being_written(path: str | Path) -> bool:
    """Whether a robobs process holds ``path`` (a partial file) under its writer's lock now."""
    if fcntl is None:
        return False
    try:
        with open(path, "rb") as f:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    except OSError:
        pass
    return False


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)          # symlinks followed; hard links share an inode
    except OSError:                            # one of them does not exist (or is dangling)
        return a.resolve() == b.resolve()


class PartialFile:
    """``OUT.partial``, created (emptied if a killed writer left it) and locked for this
    process; ``commit`` renames it onto ``OUT``, ``release`` leaves it where it is.

    ``mkdir``: create ``OUT``'s missing parent directories first.
    """

    def __init__(self, out: str | Path, what: str, *, mkdir: bool = False):
        self.out = Path(out)
        self.path = partial_path(self.out)
        if self.out.is_dir():                  # the rename onto it would fail at the end
            raise RecordingError(f"{self.out}: is a directory; {what} must be a file")
        try:
            if mkdir:
                self.out.parent.mkdir(parents=True, exist_ok=True)
            self._lock = _open_locked(self.path)
        except BlockingIOError:
            raise RecordingError(f"{self.out}: another robobs process is writing it now "
                                 f"({self.path} is locked); wait for it to end or give "
                                 f"another output") from None
        except OSError as exc:
            reason = ("a parent is not a directory"
                      if isinstance(exc, (FileExistsError, NotADirectoryError)) else exc.strerror)
            raise RecordingError(f"{self.out}: cannot write {what} ({reason})") from None

    def commit(self) -> None:
        """Rename the whole file onto ``OUT`` (under the lock), then release it."""
        os.replace(self.path, self.out)
        self.release()

    def discard(self) -> None:
        """Remove the partial file (a write that failed) and release it."""
        self.path.unlink(missing_ok=True)
        self.release()

    def release(self) -> None:
        if not self._lock.closed:
            self._lock.close()


def _open_locked(path: Path):
    """``path`` opened, exclusively locked and emptied; ``BlockingIOError`` if another process
    holds it. Retries if its writer renamed it away between our open and our lock."""
    while True:
        f = open(path, "ab")                   # creates it; does not truncate a writer's file
        try:
            if fcntl is not None:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            try:
                here = os.stat(path)
            except FileNotFoundError:
                here = None
            mine = os.fstat(f.fileno())
            if here is not None and (here.st_ino, here.st_dev) == (mine.st_ino, mine.st_dev):
                f.truncate(0)
                return f
        except BaseException:
            f.close()
            raise
        f.close()                              # we locked a file renamed into place: again


def write_replacing(out: str | Path, what: str, write) -> None:
    """``write(partial_path)`` then rename it onto ``out`` (its missing parent directories
    created first, as every writer does); on any error the partial file is removed and
    ``out`` is left as it was."""
    part = PartialFile(out, what, mkdir=True)
    try:
        write(part.path)
    except BaseException:
        part.discard()
        raise
    part.commit()


def default_output(directory: Path, stem: str, overrides: dict, suffix: str) -> Path:
    """``directory/stem.suffix``, or with overrides ``directory/stem@k1=v1@k2=v2.suffix``:
    readable, file-name safe (other characters become ``_``), in the order given, and at most
    ``MAX_TAIL`` characters of overrides; a name that had to be changed or cut gets
    ``~<8 hex digits>`` of a hash of the overrides, so different overrides get different
    names."""
    if not overrides:
        return directory / f"{stem}{suffix}"
    tail = "".join(f"@{key}={_text(value)}" for key, value in overrides.items())
    safe = _SAFE.sub("_", tail)[:MAX_TAIL]
    if safe != tail:
        digest = hashlib.sha256(json.dumps(list(overrides.items()), sort_keys=True,
                                           default=str).encode()).hexdigest()[:8]
        safe += f"~{digest}"
    return directory / f"{stem}{safe}{suffix}"


def _text(value) -> str:
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))
