"""Which MJCF files a run used, and their sha256, so a recording can tell when one changed.

The files are the scenario's ``plant.model`` and ``controller.model`` (absolute in the
resolved scenario, ``Scenario.to_dict``) and every file they ``<include>`` (MJCF resolves an
include relative to the including file's directory), each once, in that order.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path


def mjcf_files(scenario: dict) -> list[Path]:
    """The MJCF files of a resolved scenario (plain data), with their includes."""
    roots = [(scenario.get(part) or {}).get("model") for part in ("plant", "controller")]
    seen: list[Path] = []
    todo = [Path(r) for r in roots if r]
    while todo:
        path = todo.pop(0)
        if path in seen:
            continue
        seen.append(path)
        try:
            tree = ET.parse(path)
        except (OSError, ET.ParseError):
            continue                        # missing or unreadable: its hash says so
        todo += [path.parent / inc.get("file") for inc in tree.iter("include")
                 if inc.get("file")]
    return seen


def sha256(path: Path) -> str | None:
    """The file's sha256 in hex, or None if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def file_hashes(scenario: dict) -> dict[str, str | None]:
    """{path: sha256} of every MJCF file of ``scenario`` (``mjcf_files``)."""
    return {str(p): sha256(p) for p in mjcf_files(scenario)}


def changes(recorded: dict[str, str | None]) -> list[str]:
    """One line per recorded file that is missing now or whose sha256 differs."""
    out = []
    for path, digest in recorded.items():
        now = sha256(Path(path))
        if now is None:
            out.append(f"{path}: missing or unreadable now (the run used it)")
        elif now != digest:
            out.append(f"{path}: changed since the run (sha256 {digest[:12] if digest else None}"
                       f"... then, {now[:12]}... now): a re-run may not give the same numbers")
    return out
