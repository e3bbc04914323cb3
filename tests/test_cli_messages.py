"""A new user's bad input and what the command line tells them (NEWUSER_FINDINGS items 7,
10, 11, 12, 14): one line naming the value, exit 2, nothing written, no traceback; and
summary lines that say what ran."""

from __future__ import annotations

import zipfile

import pytest

from fxsmc.cli import main


def _refused(capsys, argv, *fragments, out=None) -> str:
    """Run `fxsmc argv` in process: exit 2, one line on stderr holding every fragment, no
    traceback, `out` (if given) not written. Returns the line."""
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, err
    if out is not None:
        assert not out.exists()
    return err


@pytest.fixture(scope="module")
def fmus_dir(tmp_path_factory):
    """A law FMU (NFTSMC2), the plant and the reference FMU, built once for the module."""
    from fmus.build import build_component_fmu, build_fmu
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    d = tmp_path_factory.mktemp("fmus")
    text = write_urdf(TABLE2_ARM)
    build_fmu("NFTSMC2", text, d / "NFTSMC2.fmu")
    build_component_fmu("plant", text, d / "Plant.fmu")
    build_component_fmu("reference", text, d / "Reference.fmu")
    return d


def _rewrite(src, dst, change) -> None:
    """Copy the FMU `src` to `dst`, each member's bytes through change(name, data) (None:
    leave the member out)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = change(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info, data)


# -- item 7: tracebacks on bad input ------------------------------------------------------

def test_monte_carlo_config_that_is_not_a_mapping(tmp_path, capsys):
    cfg = tmp_path / "x.yaml"
    cfg.write_text("just a string\n")
    out = tmp_path / "mcb"
    _refused(capsys, ["monte-carlo", "--law", "NFTSMC2", "--samples", "2", "--config",
                      str(cfg), "--out", str(out)], f"--config {cfg}", "mapping", out=out)


def test_run_fmu_whose_library_cannot_be_loaded(tmp_path, capsys, fmus_dir):
    bad = tmp_path / "badso.fmu"
    _rewrite(fmus_dir / "NFTSMC2.fmu", bad,
             lambda n, b: bytes(len(b)) if n.endswith(".so") else b)
    out = tmp_path / "o.mcap"
    _refused(capsys, ["run", "--law", "NFTSMC2", "--duration", "0.1", "--fmu", str(bad),
                      "--out", str(out), "--no-progress"],
             f"--fmu {bad}", "cannot be loaded", "binaries/linux64/NFTSMC2.so", out=out)


def test_run_fmu_without_a_binary_for_this_platform(tmp_path, capsys, fmus_dir):
    bare = tmp_path / "nobin.fmu"
    _rewrite(fmus_dir / "NFTSMC2.fmu", bare,
             lambda n, b: None if n.startswith("binaries/") else b)
    out = tmp_path / "o.mcap"
    line = _refused(capsys, ["run", "--law", "NFTSMC2", "--duration", "0.1", "--fmu",
                             str(bare), "--out", str(out), "--no-progress"],
                    f"--fmu {bare}", "binaries/linux64", "fxsmc fmu build", "sources",
                    out=out)
    assert "Cannot find shared library" not in line


def test_run_longer_than_the_paper_circle_stays_in_reach(tmp_path, capsys):
    """The drifting circle leaves the reachable workspace at t = 199.7 s: --duration 250 is
    refused before the run, naming --duration and the time, as --circle-drift is."""
    out = tmp_path / "long.mcap"
    line = _refused(capsys, ["run", "--duration", "250", "--via", "python", "--out",
                             str(out), "--no-progress"], "--duration", "out of reach",
                    out=out)
    assert "t = 199.7" in line and "leaves the arm's reach" in line
    assert "--circle-drift" not in line.partition(":")[0]  # the flag the user gave, only


def test_run_through_the_shoulder_singularity_says_so_not_out_of_reach(tmp_path, capsys):
    """At t = 84.8 s the drifting circle passes the shoulder's axis (a singular point of the
    IK, inside the reach): the line says that, not that the arm's reach is left."""
    out = tmp_path / "long.mcap"
    line = _refused(capsys, ["run", "--duration", "150", "--via", "python", "--out",
                             str(out), "--no-progress"], "--duration", "singular", out=out)
    assert "passes the shoulder's singular axis" in line and "reach" not in line


# -- item 10: the wrong kind of FMU -------------------------------------------------------

@pytest.mark.parametrize("option, given, kind, whose", [
    ("--reference-fmu", "Plant.fmu", "reference", "the plant's: modelName Plant"),
    ("--plant-fmu", "NFTSMC2.fmu", "plant", "a law's: modelName NFTSMC2"),
    ("--plant-fmu", "Reference.fmu", "plant", "the reference's: modelName Reference"),
])
def test_system_build_names_the_wrong_kind_of_fmu(tmp_path, capsys, fmus_dir, option, given,
                                                   kind, whose):
    out = tmp_path / "sb"
    line = _refused(capsys, ["system", "build", "--law", "FxNTSMC", "--duration", "0.5",
                             option, str(fmus_dir / given), "--out", str(out)],
                    f"{option} {fmus_dir / given}: not a {kind} FMU", whose, out=out)
    assert ".fxsmc-system-" not in line and "component '" not in line


def test_run_fmu_of_the_plant_is_not_a_law_fmu(tmp_path, capsys, fmus_dir):
    out = tmp_path / "o.mcap"
    line = _refused(capsys, ["run", "--fmu", str(fmus_dir / "Plant.fmu"), "--out", str(out)],
                    "not a law FMU", "the plant's: modelName Plant", out=out)
    assert "0 joints" not in line


# -- item 11: a check that could not run is not [ok] --------------------------------------

def test_validate_counts_a_check_that_could_not_run_as_failed(tmp_path, capsys, fmus_dir):
    bad = tmp_path / "badso.fmu"
    _rewrite(fmus_dir / "NFTSMC2.fmu", bad,
             lambda n, b: bytes(len(b)) if n.endswith(".so") else b)
    assert main(["fmu", "validate", str(bad)]) == 2
    lines = capsys.readouterr().out.splitlines()
    i = next(k for k, ln in enumerate(lines) if "no Python needed" in ln)
    assert lines[i].strip().startswith("[FAIL]"), lines[i]
    detail = lines[i + 1]
    assert "could not check" in detail and "nm -D" in detail, detail
    assert "\n" not in detail and len(detail) < 300
    # the good FMU's check still runs and passes
    assert main(["fmu", "validate", str(fmus_dir / "NFTSMC2.fmu")]) == 0
    out = capsys.readouterr().out
    assert "[ok]   no Python needed: ldd: " in out and "could not" not in out


# -- item 12: unclear messages ------------------------------------------------------------

def test_directories_are_called_directories(tmp_path, capsys):
    d = tmp_path / "adir"
    d.mkdir()
    (tmp_path / "dir.mcap").mkdir()
    (tmp_path / "X.fmu").mkdir()
    _refused(capsys, ["metrics", str(d)], f"{d} is a directory")
    _refused(capsys, ["fmu", "validate", str(tmp_path / "X.fmu")], "is a directory")
    _refused(capsys, ["system", "run", str(d), "--out", str(tmp_path / "r.mcap")],
             f"{d} is a directory")
    _refused(capsys, ["run", "--fmu", str(d), "--out", str(tmp_path / "r.mcap")],
             f"--fmu {d} is a directory")
    _refused(capsys, ["system", "run", str(tmp_path / "s.ssp"), "--out",
                      str(tmp_path / "dir.mcap")], "dir.mcap is a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X.fmu", "adir", "dir.mcap"]
    assert not any(d.iterdir())


def test_monte_carlo_duration_nan_must_be_finite(tmp_path, capsys):
    for bad in ("nan", "inf"):
        _refused(capsys, ["monte-carlo", "--samples", "1", "--duration", bad, "--out",
                          str(tmp_path / "mc")], f"--duration {bad}: must be finite",
                 out=tmp_path / "mc")


@pytest.mark.parametrize("flag", ["--set", "--scale"])
def test_fmu_build_has_no_set_and_says_how_gains_are_set(tmp_path, capsys, flag):
    with pytest.raises(SystemExit) as info:
        main(["fmu", "build", "--law", "FxNTSMC", flag, "beta=2" if flag == "--set" else "0.3",
              "--out", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert f"fxsmc fmu build has no {flag}" in err and "tunable parameters" in err
    assert "fmus/README.md" in err and "did you mean" not in err
    assert not (tmp_path / "f").exists()


def test_workflow_config_errors_name_the_key_the_user_wrote():
    import copy

    from cosim.sweep import SweepError, check_config, load_config
    from filerules import REPO_ROOT

    cfg = load_config(REPO_ROOT / "workflows" / "smoke.yaml")
    schema = REPO_ROOT / "workflows" / "config.schema.yaml"
    nan = copy.deepcopy(cfg)
    nan.setdefault("defaults", {})["duration_s"] = float("nan")
    gain = copy.deepcopy(cfg)
    gain.setdefault("gains", {}).setdefault("NFTSMC2", {})["K2"] = -1
    for bad, key in ((nan, "defaults.duration_s:"), (gain, "gains.NFTSMC2.K2:")):
        with pytest.raises(SweepError) as info:
            check_config(bad, schema)
        assert [p.partition(" ")[0] for p in info.value.problems] == [key], info.value.problems


def test_one_number_is_one_number(tmp_path, capsys):
    line = _refused(capsys, ["run", "--set", "beta=1,2", "--out", str(tmp_path / "r.mcap")])
    assert "expected one number, got 2" in line and "1 numbers" not in line


def test_warnings_are_one_line_of_ours(tmp_path, capfd):
    out = tmp_path / "w.mcap"
    rc = main(["run", "--duration", "0.01", "--set", "lam=100", "--via", "python",
               "--plant", "reference", "--out", str(out), "--no-progress"])
    err = capfd.readouterr().err
    assert rc == 0, err
    lines = err.strip().splitlines()
    assert lines and all(ln.startswith("fxsmc run: warning: FxNTSMC: (kappa1[") for ln in lines)
    assert len(lines) == len(set(lines)) == 3  # one per joint, each once
    assert "<string>" not in err and "ParameterWarning" not in err


def test_interrupt_names_the_subcommand(tmp_path, capsys, monkeypatch):
    import fxsmc.system_cli

    def stop(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(fxsmc.system_cli, "_cmd_build", stop)
    rc = main(["system", "build", "--law", "FxNTSMC", "--out", str(tmp_path / "sb")])
    assert rc == 130
    assert capsys.readouterr().err.strip() == "fxsmc system build: interrupted"


def test_the_diverged_reason_says_the_true_velocity_or_the_cap(tmp_path, capsys):
    """PyBullet clamps |dq| at its cap: --dq0 1e9 is not reported as |dq| = 1e+06."""
    rc = main(["run", "--duration", "0.01", "--dq0", "1e9,0,0", "--via", "python",
               "--out", str(tmp_path / "a.mcap"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "|dq| = 1e+06" not in err and "the plant's cap on joint velocity" in err
    assert "|dq(0)| = 1e+09 rad/s" in err
    rc = main(["run", "--duration", "0.01", "--dq0", "2000,0,0", "--via", "python",
               "--out", str(tmp_path / "b.mcap"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 3 and "|dq| = 1419 rad/s exceeds max_velocity_rps = 1000" in err, err


# -- item 14: summary lines say what ran --------------------------------------------------

RUN_FLAGS = [
    ["--circle-radius", "0.15"], ["--circle-omega", "0.8"], ["--circle-drift=-0.005"],
    ["--circle-center", "0.8,0.2,0.7"], ["--tau-ext-cubic=0,0,0"],
    ["--friction-coulomb", "0,0,0"], ["--friction-viscous", "1,1,1"],
    ["--tau-ext-modulated", "0,0,0"], ["--tau-ext-omega", "5"], ["--tau-ext-phase", "0"],
    ["--disturbance-model", "none"], ["--disturbance-scale", "2"],
    ["--ik-branch", "front-up"], ["--plant", "reference"], ["--scale", "0.3"],
    ["--ic", "on-path"], ["--q0=-1.6,-1,-0.4"], ["--dq0", "0.1,0,0"], ["--step", "0.002"],
    ["--substeps", "5"], ["--delay-steps", "2"], ["--noise-q", "1e-4"],
    ["--noise-dq", "1e-3"], ["--noise-seed", "3"], ["--encoder-counts", "65536"],
    ["--substep", "1e-4"],
]


def _run_scenario(*flags):
    from fxsmc.cli import _scenario_from_args, build_parser

    args = build_parser().parse_args(["run", "--out", "x.mcap", *flags])
    return _scenario_from_args(args)


@pytest.mark.parametrize("flags", RUN_FLAGS, ids=lambda f: f[0].partition("=")[0])
def test_the_run_summary_names_each_flag_that_changes_the_experiment(flags):
    from fxsmc.usage import scenario_summary

    flag = flags[0].partition("=")[0]
    summary = scenario_summary(_run_scenario(*flags))
    assert summary.startswith("paper, ") and flag in summary, summary
    assert summary.count("--") == 1, summary  # that flag only


def test_the_run_summary_without_flags_is_todays(tmp_path, capsys):
    from fxsmc.usage import scenario_summary

    assert scenario_summary(_run_scenario()) == "paper"
    assert scenario_summary(_run_scenario("--set", "beta=3")) == "paper, beta=3"
    out = tmp_path / "r.mcap"
    assert main(["run", "--duration", "0.01", "--via", "python", "--circle-radius", "0.15",
                 "--delay-steps", "2", "--set", "beta=3", "--out", str(out),
                 "--no-progress"]) == 0
    line = capsys.readouterr().out
    assert f"wrote {out}: FxNTSMC (paper, beta=3, --circle-radius 0.15, --delay-steps 2), " \
           "10 steps" in line, line


def test_the_system_build_summary_names_the_effects(tmp_path, capsys):
    from fxsmc.cli import build_parser
    from fxsmc.system_cli import scenario_from_args
    from fxsmc.usage import scenario_summary

    def summary(*flags):
        args = build_parser().parse_args(["system", "build", "--law", "NFTSMC2", "--out",
                                          "sb", *flags])
        return scenario_summary(scenario_from_args(args), skip=("plant", "step_s"))

    assert summary() == "paper"
    got = summary("--delay-steps", "2", "--noise-q", "1e-4", "--encoder-counts", "65536",
                  "--substep", "1e-4")
    assert got == ("paper, --substep 0.0001, --delay-steps 2, --noise-q 0.0001, "
                   "--encoder-counts 65536"), got
    out = tmp_path / "sb"
    assert main(["system", "build", "--law", "NFTSMC2", "--duration", "0.5", "--delay-steps",
                 "2", "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "NFTSMC2 (paper, --delay-steps 2), 0.5 s, step 0.001 s" in line, line


# -- item 15 (help and wording) -----------------------------------------------------------

def _help(capsys, argv) -> str:
    with pytest.raises(SystemExit):
        main([*argv, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_bench_help_says_what_the_paper_case_subset_is(capsys):
    from cosim.sweep import expand, load_config
    from filerules import REPO_ROOT

    text = _help(capsys, ["bench"])
    assert "6-run" not in text and "each law and set once" in text
    cfg = load_config(REPO_ROOT / "workflows" / "config.yaml")
    spec = cfg["studies"]["paper_case"]
    assert len(spec["ics"]) == len(spec["scales"]) == 1  # what "once" says
    cfg["studies"] = {"paper_case": spec}
    assert len(expand(cfg)) == len(spec["laws"]) * len(spec["params"])


def test_fmu_build_help_names_every_component(capsys):
    from fmus.cli import COMPONENTS

    text = _help(capsys, ["fmu", "build"])
    for stem in COMPONENTS.values():
        assert f"DIR/{stem}.fmu" in text, stem


def test_the_report_counts_one_recorded_run_in_the_singular():
    from filerules import REPO_ROOT

    template = (REPO_ROOT / "reports" / "templates" / "report.html.j2").read_text()
    import jinja2

    line = next(ln for ln in template.splitlines() if "recorded run" in ln)
    start = line.index("from ")
    piece = line[start:line.index(".", start) + 1]
    render = jinja2.Environment().from_string(piece).render
    assert render(n_runs=1) == "from 1 recorded run."
    assert render(n_runs=8) == "from 8 recorded runs."
