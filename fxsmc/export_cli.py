"""`fxsmc export RUN.mcap --format csv|mat|parquet --out FILE`: a recording's time series in
a format a spreadsheet, MATLAB or a data-frame library opens.

csv and parquet: one table, the time column `t [s]` first, then one column per signal and
joint in the recording's channel order, named with its unit: `q[1] [rad]`, `tau[2] [N m]`,
`x_d[3] [m]`; `[-]` where the recording has no unit (the sliding variable s, whose unit
depends on the law). Values are the recorded float64 values; the CSV writes each as its
shortest round-trip decimal, so reading it back gives the same bits. Channels recorded at
other times than the first (none in this project's recordings) are joined on t, empty where
a channel has no sample.
mat (MATLAB 5, scipy.io.savemat): `t` (K x 1) and one K x n matrix per signal (`q`, `dq`,
`tau`, ...), `units.<signal>` the unit strings, `topics.<signal>` its channel.
parquet needs pyarrow (not a dependency of fxsmc: `pip install pyarrow`).
The Foxglove-only channels (robot description, frames, scene) are not time series and are
left out. Without --format the --out name's suffix gives the format (else csv); a --format
that the suffix contradicts (`--format mat --out x.csv`) is refused. Bad input (no such
file, not an MCAP recording, an unknown format) is one line, exit 2, and nothing is
written; the output is written atomically.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fxsmc.usage import UsageError, check_out

FORMATS = ("csv", "mat", "parquet")
NO_UNIT = "-"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "export", help="write a recording's time series as CSV, MATLAB .mat or Parquet",
        description="Write every signal of an MCAP recording (fxsmc run) as one table: "
                    "`t [s]`, then one column per signal and joint with its unit, e.g. "
                    "`q[1] [rad]` (csv, parquet), or one matrix per signal (mat).")
    p.add_argument("mcap", metavar="RUN.mcap")
    p.add_argument("--format", metavar="FORMAT",
                   help="csv, mat (MATLAB, via scipy) or parquet (needs pyarrow); default: "
                        "the --out name's suffix (.csv, .mat, .parquet), else csv")
    p.add_argument("--out", required=True, metavar="FILE", help="file to write")
    p.set_defaults(func=cmd_export)


def signal_table(frames: dict):
    """One DataFrame: `t [s]` and every column of every channel as `name [unit]`."""
    import pandas as pd

    table = None
    for df in frames.values():
        units = df.attrs.get("units", {})
        named = {c: f"{c} [{units.get(c.partition('[')[0], NO_UNIT)}]"
                 for c in df.columns if c != "t"}
        part = df.rename(columns={"t": "t [s]", **named})
        if table is None:
            table = part
        elif len(part) == len(table) and (part["t [s]"].to_numpy()
                                          == table["t [s]"].to_numpy()).all():
            table = pd.concat([table, part.drop(columns="t [s]")], axis=1)
        else:
            table = table.merge(part, on="t [s]", how="outer", sort=True)
    if table is None:
        raise UsageError("the recording has no time series")
    return table


def _mat_dict(frames: dict) -> dict:
    import numpy as np

    first = next(iter(frames.values()))
    out: dict = {"t": first["t"].to_numpy().reshape(-1, 1), "units": {}, "topics": {}}
    for topic, df in frames.items():
        if not (df["t"].to_numpy() == out["t"][:, 0]).all():
            raise UsageError(f"channel {topic} has other times than the first channel: "
                             f"export it as csv (joined on t)")
        bases = dict.fromkeys(c.partition("[")[0] for c in df.columns if c != "t")
        for base in bases:
            cols = [c for c in df.columns if c.partition("[")[0] == base]
            out[base] = np.ascontiguousarray(df[cols].to_numpy())
            out["units"][base] = df.attrs.get("units", {}).get(base, NO_UNIT)
            out["topics"][base] = topic
    return out


def cmd_export(args: argparse.Namespace) -> int:
    from cosim.recording import RecordingError, read_run
    from filerules import atomic_output

    src, out = Path(args.mcap), Path(args.out)
    named = out.suffix.lower().lstrip(".")
    if args.format is None:  # the name says it, else csv (the default it always was)
        fmt = named if named in FORMATS else "csv"
    else:
        fmt = args.format.lower()
        if fmt not in FORMATS:
            raise UsageError(f"--format {args.format}: not one of {', '.join(FORMATS)}")
        if named in FORMATS and named != fmt:
            raise UsageError(f"--format {args.format} with --out {out.name}: a .{named} name "
                             f"for a {fmt} file; name it {out.stem}.{fmt} or leave out --format")
    if not src.is_file():
        raise UsageError(f"{src}: no such file")
    if out.is_dir():
        raise UsageError(f"--out {out} is a directory; give a file such as {out}/run.{fmt}")
    if out.exists() and out.resolve() == src.resolve():
        raise UsageError(f"--out {out}: that is the recording itself")
    check_out("--out", out)
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise UsageError("--format parquet needs pyarrow, which is not installed "
                             "(pip install pyarrow), or use --format csv|mat") from None
    try:
        frames = read_run(src)
    except (RecordingError, OSError) as exc:
        raise UsageError(str(exc)) from None
    frames = {k: v for k, v in frames.items() if "t" in v.columns}
    if not frames:
        raise UsageError(f"{src}: the recording has no time series")
    if fmt == "mat":
        from scipy.io import savemat

        data = _mat_dict(frames)
        with atomic_output(out) as tmp:
            savemat(tmp, data, appendmat=False, oned_as="column")
        what = f"{len(data) - 3} signals"
    else:
        table = signal_table(frames)
        with atomic_output(out) as tmp:
            if fmt == "csv":
                table.to_csv(tmp, index=False)
            else:
                table.to_parquet(tmp, index=False)
        what = f"{table.shape[1] - 1} columns"
    n_rows = len(next(iter(frames.values())))
    print(f"wrote {out}: {what}, {n_rows} rows of {src.name} ({fmt})")
    return 0
