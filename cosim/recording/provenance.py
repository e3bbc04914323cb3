"""Provenance in a recording's metadata: package versions, the git commit, the host, and
the str -> str encoding MCAP metadata records need.

    package_versions(["numpy"]) -> {"numpy": "2.4.6"}
    git_commit(repo_dir)        -> "<40 hex>" (+ "+dirty"), or "unknown"
    host_info()                 -> the `HOST_RECORD`: what may differ between identical runs
"""

from __future__ import annotations

import json
import os
import platform
import re
import socket
import subprocess
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _dist_version
from typing import Any

import numpy as np


def package_versions(names: Iterable[str]) -> dict[str, str]:
    """Installed versions, e.g. ``{"numpy": "2.4.6"}``; ``"not installed"`` if absent."""
    out: dict[str, str] = {}
    for name in names:
        try:
            out[name] = _dist_version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def git_commit(repo_dir: str | os.PathLike[str]) -> str:
    """The HEAD commit of the repository holding ``repo_dir``, never raising.

    Returns ``"unknown"`` outside a git work tree (or without git), else the full hash,
    with ``"+dirty"`` appended when ``git status`` reports changes, untracked files
    included: an untracked module changes what runs as surely as an edited one.
    """

    def git(*args: str) -> str | None:
        try:
            proc = subprocess.run(
                ["git", "-C", os.fspath(repo_dir), *args],
                capture_output=True,
                text=True,
                errors="replace",
                timeout=30,
                check=False,
                stdin=subprocess.DEVNULL,
                # git status may otherwise rewrite the index, racing a concurrent git process.
                env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},
            )
        except (OSError, subprocess.SubprocessError, ValueError):
            return None
        return proc.stdout if proc.returncode == 0 else None

    head = git("rev-parse", "--verify", "HEAD")
    commit = head.strip() if head else ""
    if not re.fullmatch(r"[0-9a-f]{40}|[0-9a-f]{64}", commit):
        return "unknown"
    status = git("status", "--porcelain")
    # If the state cannot be read, claiming a clean tree would be the unsafe answer.
    return commit if status == "" else commit + "+dirty"


def host_info() -> dict[str, str]:
    """What may differ between two identical runs: the `HOST_RECORD` contents."""
    return {
        "wall_clock_utc": datetime.now(UTC).isoformat(timespec="milliseconds"),
        "hostname": socket.gethostname(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def encode_metadata(record: str, metadata: Mapping[str, Any]) -> dict[str, str]:
    """str → str for an MCAP metadata record; keys sorted so equal dicts give equal bytes."""
    out: dict[str, str] = {}
    for key in sorted(metadata):
        if not isinstance(key, str) or not key:
            raise TypeError(f"metadata {record!r}: keys must be non-empty str, got {key!r}")
        value = metadata[key]
        if isinstance(value, str):
            if value.startswith("{"):
                raise ValueError(
                    f"metadata {record!r} key {key!r}: a str value may not begin with '{{' "
                    "(reserved for JSON-encoded dicts); pass the dict itself"
                )
            out[key] = value
        elif isinstance(value, Mapping):
            try:
                out[key] = json.dumps(
                    value,
                    sort_keys=True,
                    separators=(",", ":"),
                    ensure_ascii=False,
                    allow_nan=False,
                    default=_json_default,
                )
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"metadata {record!r} key {key!r}: {exc}") from exc
        else:
            raise TypeError(
                f"metadata {record!r} key {key!r}: values must be str or dict, "
                f"got {type(value).__name__}"
            )
    return out
