"""File conventions every layer shares: atomic outputs, where caches live, log lines.

Why a package of its own: these rules are not physics, and every layer writes files (the
URDF and the native plant's cache in `plant`, FMUs in `fmus`, recordings in `cosim`, tables
and figures in `reports`). As the bottom layer (ARCHITECTURE.md) it imports none of ours,
so each layer follows one copy of the rules, and `reports` reads recordings without
importing the plant (tests/test_report_pipeline.py checks that by imports).

    atomic_write_text(path, text)        # a reader sees the old file or the whole new one
    with atomic_output(path) as tmp:     # for writers that need a path (zip, compiler)
        write_into(tmp)
    cache_dir(env="FXSMC_FMU_CACHE", checkout="results/fmus/cache", user="fmus")
    build_once(path, build)              # a cached file built by one process, not by each
    append_log(log_path, "one line")
    output_problem("--out", path)        # an output that cannot be written, before the work

Outputs honour the umask like a plain `open(path, "w")`: the temporary file is created
with mode 0o666 (0o777 for executables) and the umask applies; `tempfile.mkstemp` would
leave 0600, which hides shared results and caches from other users.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


# The project's source folders: an output written into one of them (`--out fmus`) would mix
# generated files with the code (and `fmus/` is the package the FMU builder itself is).
SOURCE_FOLDERS = ("filerules", "plant", "controllers", "fmus", "cosim", "reports", "fxsmc",
                  "workflows", "tests", "foxglove")


def source_folder_of(path: str | os.PathLike) -> str | None:
    """The project source folder (`SOURCE_FOLDERS`, beside this package) that `path` is or
    lies in, or None. The path need not exist; symbolic links are resolved."""
    target = Path(path).resolve()
    for name in SOURCE_FOLDERS:
        folder = (REPO_ROOT / name).resolve()
        if folder.is_dir() and (target == folder or folder in target.parents):
            return name
    return None


def source_folder_problem(option: str, path: str | os.PathLike) -> str | None:
    """The one-line refusal of an output `path` inside a source folder, or None."""
    name = source_folder_of(path)
    if name is None:
        return None
    return (f"{option} {path}: inside the project's source folder {name}/; write outputs "
            f"elsewhere, e.g. under results/ ({option} results/{Path(path).name})")


def output_problem(option: str, path: str | os.PathLike) -> str | None:
    """The one-line refusal of an output `path` (a file or a folder to create) that
    cannot be written, or None: inside a source folder, below a file (`afile/run.mcap`), or
    in a folder where nothing can be created (/proc, no write permission). Asked before the
    work, so that a run is not simulated for nothing; nothing is created to find out (a
    hidden probe file in the nearest existing folder, removed at once)."""
    problem = source_folder_problem(option, path)
    if problem:
        return problem
    target = Path(path).absolute()
    folder = target if target.is_dir() else target.parent  # a folder given: write into it
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        return f"{option} {path}: {folder} is a file, not a folder"
    try:
        probe, fd = create_temp(folder / (target.name or "out"))
    except OSError as exc:
        return f"{option} {path}: cannot write into {folder} ({exc.strerror or exc})"
    try:  # created: writing works; the probe goes whatever happens next
        os.close(fd)
    finally:
        probe.unlink(missing_ok=True)
    return None


TEMP_NAME = ".{name}.{token}.tmp"  # hidden, and never named like an output


def create_temp(path: str | os.PathLike, *, mode: int = 0o666,
                pattern: str = TEMP_NAME) -> tuple[Path, int]:
    """A new hidden file beside `path`, opened for writing: (its path, the file descriptor).
    Its name is `pattern` with {name} = the target's name and {token} random hex; `mode` is
    filtered by the umask, as open() does."""
    path = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    while True:
        tmp = path.with_name(pattern.format(name=path.name, token=secrets.token_hex(4)))
        try:
            return tmp, os.open(tmp, flags, mode)
        except FileExistsError:
            continue


@contextmanager
def atomic_output(path: str | os.PathLike, *, mode: int = 0o666) -> Iterator[Path]:
    """Yield a temporary path beside `path` (an empty file, umask-filtered `mode`); fsync
    and rename it to `path` when the block ends without an exception, else delete it. The parent
    directories are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, fd = create_temp(path, mode=mode)
    os.close(fd)
    try:
        yield tmp
        # the bytes on disk before the name points at them (as atomic_write_bytes): after
        # a crash the file is the old one or the whole new one, never a truncated one
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically (fsync'ed before the rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, fd = create_temp(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """`atomic_write_bytes` of the UTF-8 text (newlines written as given)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def in_checkout() -> bool:
    """True when the packages run from a source checkout (an editable install or
    PYTHONPATH), not from an installed copy in site-packages."""
    return (REPO_ROOT / "pyproject.toml").is_file()


def cache_dir(*, env: str, checkout: str, user: str) -> Path:
    """Where a cache lives: ``$<env>`` if set; else ``<checkout root>/<checkout>`` when
    running from a source checkout (the README's `results/...` paths); else the user's cache
    directory, ``${XDG_CACHE_HOME:-~/.cache}/fxsmc/<user>`` (never site-packages)."""
    value = os.environ.get(env)
    if value:
        return Path(value)
    if in_checkout():
        return REPO_ROOT / checkout
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "fxsmc" / user


def build_once(path: str | os.PathLike, build: Callable[[Path], object]) -> Path:
    """`path`, calling `build(path)` first when it is not a file, with the other processes
    that want the same `path` waiting meanwhile (an exclusive lock on `<path>.lock`), so
    that parallel jobs or test workers build a cache entry once instead of each building
    it. `build` must write `path` atomically (`atomic_output`): a process that does not
    take the lock (an older copy) then still sees the old file or the whole new one."""
    path = Path(path)
    if path.is_file():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as lock:
        try:
            import fcntl
        except ImportError:  # no POSIX locks (Windows): concurrent builders stay safe, only
            fcntl = None    # not shared
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
        if not path.is_file():  # another process may have built it while this one waited
            build(path)
    return path


def append_log(log_path: str | os.PathLike, text: str) -> None:
    """Append `text` as one line (its trailing newlines folded into one) to a log file."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a", encoding="utf-8") as fh:
        fh.write(text.rstrip("\n") + "\n")
