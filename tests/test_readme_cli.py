"""The README documents what the command line prints, and states its numbers once."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def _metrics_table() -> str:
    start = README.index("| `fxsmc metrics` key |")
    return README[start:README.index("\n\n", start)]


def test_the_readme_lists_every_key_fxsmc_metrics_prints(tmp_path):
    out = tmp_path / "r.mcap"
    r = subprocess.run([sys.executable, "-m", "fxsmc.cli", "run", "--via", "python", "--plant",
                        "reference", "--duration", "0.05", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    m = subprocess.run([sys.executable, "-m", "fxsmc.cli", "metrics", str(out), "--window",
                        "0.01,0.05"], capture_output=True, text=True)
    assert m.returncode == 0, m.stderr
    keys = set(json.loads(m.stdout))
    table = _metrics_table()
    documented = set(re.findall(r"`([a-z_0-9]+)`", table))
    joint_keys = {k for k in keys if re.fullmatch(r"rmse_e\d+", k)}
    assert joint_keys == {"rmse_e1", "rmse_e2", "rmse_e3"}
    assert "`rmse_e1` … `rmse_en`" in table  # one key per joint, any number of joints
    missing = sorted(keys - joint_keys - documented)
    assert not missing, f"README's metrics table misses {missing}"
    # every row has a unit column and a meaning
    for row in table.splitlines()[2:]:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row.strip("|"))]
        assert len(cells) == 3 and cells[1] and len(cells[2]) > 10, row


def test_the_cost_of_10000_samples_is_stated_once():
    """It was "18 h" in the README and "about 21 h" in workflows/config.yaml."""
    config = (REPO / "workflows/config.yaml").read_text(encoding="utf-8")
    hours = re.compile(r"\b\d+(\.\d+)?\s*h\b")
    assert not hours.search(config), hours.search(config)
    assert "README's Performance section" in config
    assert len(hours.findall(README.split("## Performance")[1])) >= 1
    assert not hours.search(README.split("## Performance")[0].split("### Monte Carlo")[1])
