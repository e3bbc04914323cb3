"""filerules: outputs honour the umask, atomic writes leave nothing behind, one cache rule.

Every output is compared with what a plain `open(path, "w")` gives under the same umask
(the independent computation); 0o027 is used because it differs both from mkstemp's 0600
and from a hard-coded 0644.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import filerules as files
from plant.robot import TABLE2_ARM
from plant.urdf import write_urdf, write_urdf_file
from tests.file_modes import mode as _mode
from tests.file_modes import plain_mode as _plain_mode


def test_plain_open_gives_what_the_umask_says(tmp_path, umask):
    assert _plain_mode(tmp_path) == 0o640


@pytest.mark.parametrize("writer", ["text", "bytes", "urdf", "cli_urdf"])
def test_atomic_outputs_honour_the_umask(tmp_path, umask, writer):
    out = tmp_path / "sub" / "out.txt"
    if writer == "text":
        files.atomic_write_text(out, "hello\n")
    elif writer == "bytes":
        files.atomic_write_bytes(out, b"\x00\x01")
    elif writer == "urdf":
        write_urdf_file(TABLE2_ARM, out)
        assert out.read_text() == write_urdf(TABLE2_ARM)
    else:
        from fxsmc.cli import main

        assert main(["urdf", "--out", str(out)]) == 0
    assert _mode(out) == _plain_mode(tmp_path)
    assert [p.name for p in out.parent.iterdir()] == ["out.txt"]  # no temporary file left


def test_fmu_honours_the_umask(tmp_path, umask):
    from fmus.build import build_fmu

    out = build_fmu("NFTSMC1", write_urdf(TABLE2_ARM), tmp_path / "NFTSMC1.fmu")
    assert _mode(out) == _plain_mode(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["NFTSMC1.fmu"]


def test_native_library_honours_the_umask(tmp_path, umask):
    from plant import native

    out = native.build(tmp_path / "lib.so")
    assert _mode(out) == _plain_mode(tmp_path, executable=True) == 0o750


def test_recording_honours_the_umask(tmp_path, umask):
    from cosim.recording import Channel, RunRecorder

    out = tmp_path / "run.mcap"
    with RunRecorder(out, [Channel("/a", {"x": 1})], {}, host={}) as rec:
        rec.write("/a", 0.0, x=[1.0])
    assert _mode(out) == _plain_mode(tmp_path)


def test_a_failed_atomic_output_leaves_the_old_file(tmp_path):
    out = tmp_path / "out.txt"
    out.write_text("old")
    with pytest.raises(RuntimeError, match="boom"), files.atomic_output(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert out.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_cache_rule_env_checkout_and_user_cache(tmp_path, monkeypatch):
    from cosim import master
    from plant import native

    monkeypatch.delenv(master.CACHE_ENV, raising=False)
    monkeypatch.delenv(native.CACHE_ENV, raising=False)
    # inside a checkout: the README's results/ paths
    assert files.in_checkout()
    assert master.default_cache_dir() == files.REPO_ROOT / "results" / "fmus" / "cache"
    assert native.default_cache_dir() == files.REPO_ROOT / "results" / "native"
    # an installed copy (no pyproject.toml beside the packages): the user's cache, never
    # the packages' own directory
    monkeypatch.setattr(files, "REPO_ROOT", tmp_path / "site-packages")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert master.default_cache_dir() == tmp_path / "xdg" / "fxsmc" / "fmus"
    assert native.default_cache_dir() == tmp_path / "xdg" / "fxsmc" / "native"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert master.default_cache_dir() == tmp_path / "home" / ".cache" / "fxsmc" / "fmus"
    # the variable wins everywhere
    monkeypatch.setenv(master.CACHE_ENV, str(tmp_path / "mine"))
    assert master.default_cache_dir() == tmp_path / "mine"


def test_append_log_one_line_each(tmp_path):
    log = tmp_path / "logs" / "x.log"
    files.append_log(log, "a\n\n")
    files.append_log(log, "b")
    assert log.read_text() == "a\nb\n"


def _build_slowly(path):
    """A cache builder that takes long enough for a second process to ask meanwhile; each
    call leaves one line in builds.log."""
    import time

    path = Path(path)
    files.append_log(path.parent / "builds.log", f"built by {os.getpid()}")
    time.sleep(1.0)
    files.atomic_write_text(path, "the entry")


def _want(path):
    return str(files.build_once(path, _build_slowly))


def test_build_once_builds_a_cache_entry_once_for_concurrent_processes(tmp_path):
    """Two processes (parallel jobs, test workers) that want the same missing entry: one
    builds it, the other waits and takes it; a later call builds nothing."""
    from concurrent.futures import ProcessPoolExecutor

    path = tmp_path / "key" / "entry.bin"
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(abs, [0, 0]))  # both workers up before they ask
        got = list(pool.map(_want, [path, path]))
    assert got == [str(path), str(path)]
    assert path.read_text() == "the entry"
    assert len((tmp_path / "key" / "builds.log").read_text().splitlines()) == 1
    assert files.build_once(path, _build_slowly) == path
    assert len((tmp_path / "key" / "builds.log").read_text().splitlines()) == 1
