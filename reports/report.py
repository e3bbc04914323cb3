"""The self-contained HTML report: paper vs reproduced Table 4, figures, deviations,
failed runs, provenance and a verdict on each claim of the abstract.

Everything is read from files the workflow wrote (table4.csv, the figures, the paper-case
MCAP recordings); nothing is simulated here.
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import jinja2
import pandas as pd

from filerules import atomic_write_text
from reports.claims import all_verdicts
from reports.deviations import DEVIATIONS
from reports.implementation_report import implementation_section
from reports.monte_carlo_report import monte_carlo_section
from reports.paper_values import TABLE4, TABLE4_COLUMNS, TABLE4_UNITS
from reports.system_report import system_section
from reports.tables import fmt_columns, fmt_number

FIGURES: tuple[tuple[str, str, str], ...] = (
    ("fig3", "Figure 3", "Measured joint velocity and the FxDO's estimate v̂2 (FxNTSMC, paper "
     "gains, paper case), and below each joint the error v̂2 − ṗ with its RMS over [2, 20] s. "
     "The paper: the observed velocity coincides with the measured one."),
    ("fig4", "Figure 4", "True lumped uncertainty δ = p̈ − (Zu + A), from the plant's true "
     "acceleration, and the FxDO's estimate δ̂ (FxNTSMC, paper gains), and below each joint "
     "the error δ̂ − δ with its RMS over [2, 20] s (the observer verdict's numerator)."),
    ("fig5", "Figure 5", "Reference circle and the tool paths of the laws from p(0) = "
     "(−1.6, −1, −0.5) rad (paper gains): NFTSMC1 wide and translucent under NFTSMC2's "
     "dashes, each law's marker along its path, the common start as a star."),
    ("fig6", "Figure 6", "Tool-point errors e_x, e_y, e_z of the laws (paper gains); "
     "right: |e| over Table 4's window on a log scale as its RMS (line) and min-max (band) "
     "per 50 ms, FxNTSMC drawn lowest (NFTSMC2 dashed)."),
    ("fig7", "Figure 7", "Joint errors of the laws (paper gains); right: |e| over "
     "Table 4's window on a log scale, per 50 ms as in Figure 6."),
    ("fig8", "Figure 8", "Control torques of the laws (paper gains): over the whole run "
     "the mean and the min-max band per 100 ms, and a 100 ms zoom that shows the switching "
     "(chattering) of each law step by step; the y range is the 0.5–99.5 % percentiles (what "
     "it clips, e.g. the first milliseconds' spike, is named in the panel); the legend gives "
     "each law's chattering index (N m/s, summed over the joints, t ≥ 2 s)."),
    ("fig5_equal-gain", "Figure 5, equal gain", "As Figure 5 with the equal-gain set "
     "(FxNTSMC's B = 13.1)."),
    ("fig6_equal-gain", "Figure 6, equal gain", "As Figure 6 with the equal-gain set."),
    ("fig7_equal-gain", "Figure 7, equal gain", "As Figure 7 with the equal-gain set."),
    ("fig8_equal-gain", "Figure 8, equal gain", "As Figure 8 with the equal-gain set."),
    ("rmse_vs_scale", "Uncertainty study", "RMSE over [2, 20] s against the uncertainty scale "
     "s (nominal model (1 − s) × true; the paper uses s = 0.2), paper gains."),
    ("settle_vs_ic", "Initial-condition study", "Settling time (all joints within 1e-3 rad "
     "for good) against the initial joint error ‖e1(0)‖ read from each recording, with "
     "Eq. 23's sliding-phase bound of the recorded gains; filled markers: paper gains, open: "
     "equal-gain; the strip on top lists the runs that never settled."),
    ("beta_sensitivity", "β sensitivity", "FxNTSMC's RMSE and chattering for β ∈ {2.2, 2.5, 3} "
     "(the paper gives only β > 2)."),
)

# The sweep figures' studies: a config without any of them gets "Not run" in the figure's
# place, as the Monte Carlo and implementation sections say, instead of an empty plot.
FIGURE_STUDIES = {"rmse_vs_scale": ("uncertainty",),
                  "settle_vs_ic": ("initial_condition", "initial_condition_equal_gain"),
                  "beta_sensitivity": ("beta",)}

_TEMPLATE = Path(__file__).with_name("templates") / "report.html.j2"


def _img(path: Path) -> str | None:
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def table4_rows(df: pd.DataFrame, study: str = "paper_case", with_paper: bool = True
                ) -> list[dict]:
    """Table 4's rows: the paper's (with_paper) and ours per law and set, each {"law",
    "source", "values", "ratios", "cls"}; one number format per column (`fmt_columns`, the
    paper's values and ours together), and per row of ours the ratio ours/paper of each
    column ("ratios", formatted per column too; empty for the paper's rows and without
    with_paper)."""
    from reports.tables import LAW_ORDER, NOT_IN_PAPER, in_study, paper_ratio

    rows, numbers, ratios = [], [], []
    case = in_study(df, study)
    # the paper's laws, then any other registered law that was run (CTC: no paper row values)
    laws = [law for law in LAW_ORDER
            if law in TABLE4 or (not case.empty and (case["law"] == law).any())]
    for law in laws:
        if with_paper:
            paper = TABLE4.get(law)
            rows.append({"law": law, "source": "paper (Table 4)" if paper else NOT_IN_PAPER,
                         "cls": "paper"})
            if paper:
                numbers.append((len(rows) - 1, list(paper)))
            else:
                rows[-1]["values"] = ["—"] * len(TABLE4_COLUMNS)
        for pset in ("paper", "equal-gain"):
            r = case[(case["law"] == law) & (case["param_set"] == pset)]
            if r.empty:
                continue
            r = r.iloc[0]
            rows.append({"law": law, "source": f"ours, {r['params']}", "cls": f"ours-{pset}"})
            if r["status"] != "completed":
                rows[-1]["values"] = [f"{r['status']}"] * len(TABLE4_COLUMNS)
                continue
            numbers.append((len(rows) - 1, [r[c] for c in TABLE4_COLUMNS]))
            if with_paper:
                ratios.append((len(rows) - 1, [paper_ratio(law, c, r[c])
                                               for c in TABLE4_COLUMNS]))
    for (i, _), text in zip(numbers, fmt_columns([v for _, v in numbers]), strict=True):
        rows[i]["values"] = text
    blank = [""] * len(TABLE4_COLUMNS)
    for r in rows:
        r["ratios"] = blank
    for (i, _), text in zip(ratios, fmt_columns([v for _, v in ratios]), strict=True):
        rows[i]["ratios"] = text
    return rows


# The "All runs" table's column groups: (column prefix, heading, unit).
_GROUPS = (("rmse_e", "RMSE, tool point", "m"), ("rmse_e", "RMSE, joints", "rad"),
           ("settle_s_", "settling time", "s"), ("peak_tau_", "peak |τ|", "N m"),
           ("chattering_", "chattering", "N m/s"), ("observer_rmse_", "observer RMSE",
                                                    "rad/s²"))


def metrics_rows(df: pd.DataFrame) -> tuple[list[dict], list[dict]]:
    """The "All runs" table: (one dict per run: its key parts, status and formatted values;
    the column groups in display order, each {"label", "unit", "cols", "subs"} with the
    sub-headings x, y, z or the joint numbers)."""
    from reports.tables import joint_indices

    groups = []
    for prefix, label, unit in _GROUPS:
        if unit == "m":
            subs = [a for a in ("x", "y", "z") if f"rmse_e{a}" in df.columns]
            cols = [f"rmse_e{a}" for a in subs]
        else:
            subs = [str(i) for i in joint_indices(df, prefix)]
            cols = [f"{prefix}{i}" for i in subs]
        if cols:
            groups.append({"label": label, "unit": unit, "cols": cols, "subs": subs})
    cols = [c for g in groups for c in g["cols"]]
    out = []
    for _, r in df.iterrows():
        out.append({"key": [str(r["law"]), str(r["params"]), str(r["ic"]),
                            f"s{float(r['scale']):g}"],
                    "status": r["status"], "values": [r[c] for c in cols]})
    for row, text in zip(out, fmt_columns([r["values"] for r in out]), strict=True):
        row["values"] = text  # one format per column over all the runs
    return out, groups


def _paper_case_bounds(df: pd.DataFrame) -> list[dict]:
    """Eq. 23's bound of each FxNTSMC paper-case run, from its recorded gains."""
    from reports.tables import in_study

    case = in_study(df, "paper_case")
    rows = case[(case["law"] == "FxNTSMC") & case["sliding_bound_s"].notna()]
    return [{"params": r["params"], "value": fmt_number(r["sliding_bound_s"])}
            for _, r in rows.iterrows()]


ANIMATION_TITLES = {"paper": "paper gains", "equal-gain": "equal-gain set"}


def _animations(animations: dict[str, dict | None] | None) -> list[dict]:
    """The template's animation entries, one per set: {pset, title, data, box, frames}
    (data None: the section says the animation is absent)."""
    out = []
    for pset, title in ANIMATION_TITLES.items():
        data = (animations or {}).get(pset)
        entry = {"pset": pset, "title": title, "data": data}
        if data is not None:
            import json

            parsed = json.loads(data["json"])
            entry["box"] = " ".join(f"{b:g}" for b in parsed["box"])
            entry["frames"] = len(parsed["t"])
        out.append(entry)
    return out


def fmu_provenance(fmu_dir: str | Path) -> list[dict[str, Any]]:
    """One row per FMU the workflow built: results/fmus/<Law>.fmu (FMI 2.0), then
    results/fmus/fmi3/<Law>.fmu (FMI 3.0), read from the files themselves: FMI version,
    size, sha256, the GUID (2.0) or instantiation token (3.0), and the verdict of its
    <Law>.validation.txt beside it."""
    import hashlib
    import zipfile

    from lxml import etree

    fmu_dir = Path(fmu_dir)
    rows = []
    for path in sorted(fmu_dir.glob("*.fmu")) + sorted(fmu_dir.glob("fmi3/*.fmu")):
        data = path.read_bytes()
        try:
            with zipfile.ZipFile(path) as zf:
                md = etree.fromstring(zf.read("modelDescription.xml"))
            version = md.get("fmiVersion", "?")
            token = md.get("instantiationToken") or md.get("guid") or "?"
        except (zipfile.BadZipFile, KeyError, etree.XMLSyntaxError) as exc:
            version, token = "?", f"unreadable: {exc}"
        report = path.with_suffix(".validation.txt")
        lines = report.read_text(encoding="utf-8").splitlines() if report.is_file() else []
        verdict = lines[-1] if lines else "not validated"
        rows.append({"file": f"{fmu_dir.name}/{path.relative_to(fmu_dir).as_posix()}",
                     "fmi_version": version, "size": f"{len(data):,} bytes",
                     "sha256": hashlib.sha256(data).hexdigest(), "token": token,
                     "validation": verdict,
                     "ok": verdict == "clean: no problems found"})
    return rows


def build_report(*, table_csv: str | Path, figures_dir: str | Path, provenance: dict,
                 delta_rms: dict[str, float], config: dict, out_html: str | Path,
                 animations: dict[str, dict | None] | None = None,
                 fmu_dir: str | Path | None = None) -> Path:
    """animations: set -> `reports.animation.arm_animation` (None or missing: absent).
    fmu_dir: the workflow's results/fmus/ (default: beside figures_dir), for the
    provenance's list of FMUs (`fmu_provenance`)."""
    df = pd.read_csv(table_csv)
    figures_dir = Path(figures_dir)
    fmus = fmu_provenance(figures_dir.parent / "fmus" if fmu_dir is None else fmu_dir)
    from reports.case_labels import case_labels, metrics_window_text
    from reports.tables import in_study

    case = case_labels(in_study(df, "paper_case"), Path(table_csv).parent.parent)
    figs = []
    for stem, title, caption in FIGURES:
        if stem in ("fig3", "fig4"):  # the paper case's window, as their panels say
            caption = caption.replace("[2, 20] s", case.window_text)
        elif stem == "rmse_vs_scale":  # the study's own window, as the figure's title
            caption = caption.replace("[2, 20] s", metrics_window_text(
                in_study(df, "uncertainty").query("status == 'completed'")))
        entry = {"id": stem.replace("_", "-"), "title": title, "caption": caption}
        studies = FIGURE_STUDIES.get(stem, ())
        if studies and all(in_study(df, s).empty for s in studies):
            figs.append({**entry, "src": None, "not_run": studies[0]})
            continue
        src = _img(figures_dir / f"{stem}.png")
        if src is not None:
            figs.append({**entry, "src": src})
    verdicts = all_verdicts(df, delta_rms)
    monte_carlo = monte_carlo_section(config, table_csv, figures_dir)
    if monte_carlo["verdict"] is not None:
        verdicts.append(monte_carlo["verdict"])
    failed = df[df["status"] != "completed"]
    mrows, mgroups = metrics_rows(df)
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(_TEMPLATE.parent),
                             autoescape=jinja2.select_autoescape(["html", "j2"]))
    text = env.get_template(_TEMPLATE.name).render(
        table4_header=[f"RMSE({c[5:]}) [{u}]" for c, u in zip(TABLE4_COLUMNS, TABLE4_UNITS,
                                                                strict=True)],
        table4=table4_rows(df),
        case=case,
        table4_branch=table4_rows(df, "ik_branch", with_paper=False),
        figures=figs, verdicts=verdicts, deviations=DEVIATIONS,
        failed=[{"key": f"{r['law']}/{r['params']}/{r['ic']}/s{r['scale']:g}",
                 "status": r["status"], "reason": r["reason"]} for _, r in failed.iterrows()],
        n_runs=len(df), metrics=mrows, metrics_groups=mgroups,
        provenance=provenance, fmus=fmus, config=config, bounds=_paper_case_bounds(df),
        animations=_animations(animations),
        system=system_section(config, df), monte_carlo=monte_carlo,
        implementation=implementation_section(config, table_csv, figures_dir),
    )
    return atomic_write_text(out_html, text)
