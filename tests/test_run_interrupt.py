"""A long `fxsmc run` on a terminal (new user's findings, item 8): its progress bar moves,
also when each step is long (the most substeps a step may have, cosim.scenario.MAX_SUBSTEPS:
one call of the C substep loop), and Ctrl-C stops it within a step or so: the loop returns
to Python after every plant step, where the signal is seen. Nothing is written."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

from cosim.scenario import MAX_SUBSTEPS

REPO = Path(__file__).resolve().parents[1]
# tqdm's count with unit_scale: "0/1M", "37.0/1M", "1.2k/1M"
COUNT = re.compile(r"\b(\d+(?:\.\d+)?k?)/\d")


def _read(fd: int, seconds: float) -> str:
    out, end = b"", time.monotonic() + seconds
    while time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
    return out.decode(errors="replace")


def _moved(counts: list[str]) -> set[float]:
    """The distinct counts above 0 the bar showed (steps; "1.2k" is 1200)."""
    values = {float(c[:-1]) * 1000 if c.endswith("k") else float(c) for c in counts}
    return {v for v in values if v > 0}


def test_a_long_run_shows_progress_and_stops_on_ctrl_c(tmp_path):
    out = tmp_path / "long.mcap"
    master, slave = pty.openpty()
    # a terminal of 100 columns: on one of 0 (a new pty) tqdm draws a bar of nothing
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    # 60 s of steps of MAX_SUBSTEPS substeps each: hours of work, never finished here
    proc = subprocess.Popen(
        [sys.executable, "-m", "fxsmc.cli", "run", "--via", "python", "--duration", "60",
         "--substeps", str(MAX_SUBSTEPS), "--out", str(out)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave, cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(REPO)), start_new_session=True)
    os.close(slave)
    try:
        seen, counts, t_first = "", [], None
        end = time.monotonic() + 120
        while time.monotonic() < end and len(_moved(counts)) < 3:
            seen += _read(master, 1.0)
            counts = COUNT.findall(seen)
            if t_first is None and _moved(counts):
                t_first = time.monotonic()
            if t_first is not None and time.monotonic() - t_first > 40:
                break
        moved = _moved(counts)
        assert len(moved) >= 3, f"the bar did not move: {seen[-500:]!r}"
        os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C
        t_int = time.monotonic()
        # read the terminal until the child has gone (an unread pty fills, and a child
        # blocked writing its last line to it would never exit)
        rest, stopped_s = "", None
        while time.monotonic() - t_int < 60:
            rest += _read(master, 0.5)
            if proc.poll() is not None:
                stopped_s = time.monotonic() - t_int
                rest += _read(master, 0.5)
                break
        assert stopped_s is not None, f"still running 60 s after Ctrl-C: {rest[-500:]!r}"
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        os.close(master)
    assert rc == 130, (rc, rest)
    assert "interrupted" in rest, rest
    assert stopped_s < 5, stopped_s
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name != ".snakemake"]
