"""The umask the file-mode tests set, and the mode a plain open() gives under it.

0o027 differs both from mkstemp's 0600 and from a hard-coded 0644, so an output that
ignores the umask shows. conftest.py's `umask` fixture sets it for one test.
"""

from __future__ import annotations

import stat
from pathlib import Path

UMASK = 0o027


def mode(path: Path) -> int:
    """The permission bits of `path`."""
    return stat.S_IMODE(path.stat().st_mode)


def plain_mode(directory: Path, executable: bool = False) -> int:
    """The mode open() gives a new file in `directory` under the current umask (and, for an
    executable, what a linker gives: 0o777 filtered): the independent computation the
    outputs' modes are compared with."""
    probe = directory / "probe.txt"
    probe.write_text("x")
    got = mode(probe)
    probe.unlink()
    return (got | 0o111) & ~UMASK if executable else got
