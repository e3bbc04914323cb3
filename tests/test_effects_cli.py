"""The implementation effects on the command line and in the config (issue 23 items 1, 5):
`fxsmc run --delay-steps N --noise-q S --noise-dq S --noise-seed K --encoder-counts N
--substep H` (fxsmc/effect_options.py) and the same keys under `defaults` or a study. Bad
input: one line naming the flag (key) and the value, exit 2, nothing written; the config
check one line per problem."""

from __future__ import annotations

import argparse
import copy

import pytest

from cosim.recording import read_metadata, read_run
from cosim.scenario import Scenario
from cosim.sweep import SweepError, check_config, load_config
from fxsmc import effect_options
from fxsmc.cli import main
from fxsmc.usage import UsageError

SCHEMA = "workflows/config.schema.yaml"
RUN = ["run", "--law", "NFTSMC1", "--via", "python", "--plant", "reference",
       "--duration", "0.02", "--no-progress"]


@pytest.mark.parametrize(("flags", "expected"), [
    (["--delay-steps", "-1"], "--delay-steps: must be an integer >= 0 (controller steps), "
                              "got -1"),
    (["--delay-steps", "1.5"], "--delay-steps '1.5': expected an integer"),
    (["--delay-steps", "two"], "--delay-steps 'two': expected an integer"),
    (["--noise-q", "-0.001"], "--noise-q: must be a finite number >= 0 (rad), got -0.001"),
    # a negative value in exponent form is a value, not an option (argparse alone would
    # print its usage block and "expected one argument")
    (["--noise-q", "-1e-3"], "--noise-q: must be a finite number >= 0 (rad), got -0.001"),
    (["--noise-dq", "-2E-2"], "--noise-dq: must be a finite number >= 0 (rad/s), got -0.02"),
    (["--substep", "-1e-4"], "--substep: must be a finite number > 0 (s), got -0.0001"),
    (["--noise-q", "nan"], "--noise-q 'nan': must be finite"),
    (["--noise-dq", "inf"], "--noise-dq 'inf': must be finite"),
    (["--noise-dq", "1e-3x"], "--noise-dq '1e-3x': expected a number"),
    (["--noise-seed", "-1"], "--noise-seed: must be an integer in [0, 2^63), got -1"),
    (["--noise-seed", "9223372036854775808"], "--noise-seed: must be an integer in [0, "
                                              "2^63), got 9223372036854775808"),
    (["--encoder-counts", "1"], "--encoder-counts: must be an integer >= 2 (counts per "
                                "revolution), got 1"),
    (["--encoder-counts", "4096.5"], "--encoder-counts '4096.5': expected an integer"),
    (["--substep", "3e-4"], "--substep: 0.0003 does not divide step_s 0.001 into a whole "
                            "number of substeps"),
    (["--substep", "0"], "--substep: must be a finite number > 0 (s), got 0.0"),
    (["--substep", "1e-4", "--substeps", "7"], "--substeps: 7 disagrees with step_s / "
                                               "substep_s = 10 (0.001 / 0.0001)"),
    (["--step", "0.0015", "--substep", "0.001"], "--substep: 0.001 does not divide step_s "
                                                 "0.0015"),
])
def test_bad_effect_flags_are_one_line_exit_2_nothing_written(flags, expected, tmp_path,
                                                              capsys):
    out = tmp_path / "run.mcap"
    assert main([*RUN, *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("fxsmc run: error: ") and expected in err, err
    assert list(tmp_path.iterdir()) == []


def test_two_bad_flags_are_named_in_the_one_line(tmp_path, capsys):
    assert main([*RUN, "--delay-steps", "-2", "--noise-q", "-1", "--out",
                 str(tmp_path / "r.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--delay-steps:" in err and "--noise-q:" in err


def test_a_run_with_every_effect_records_them(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert main([*RUN, "--step", "0.002", "--substep", "1e-4", "--delay-steps", "2",
                 "--noise-q", "1e-4", "--noise-dq", "1e-2", "--noise-seed", "9",
                 "--encoder-counts", "65536", "--out", str(out)]) == 0
    scen = read_metadata(out)["fxsmc.run"]["scenario"]
    assert {k: scen[k] for k in ("step_s", "substep_s", "substeps", "delay_steps", "noise_q",
                                 "noise_dq", "noise_seed", "encoder_counts")} == {
        "step_s": 0.002, "substep_s": 1e-4, "substeps": 20, "delay_steps": 2,
        "noise_q": 1e-4, "noise_dq": 1e-2, "noise_seed": 9, "encoder_counts": 65536}
    frames = read_run(out)
    assert "/measured" in frames
    assert (frames["/control"]["tau[1]"].iloc[:2] == 0.0).all()


def test_without_effect_flags_the_scenario_has_none():
    p = argparse.ArgumentParser()
    effect_options.add_arguments(p)
    args = p.parse_args([])
    assert effect_options.scenario_fields(args) == {}
    sc = Scenario()
    assert effect_options.with_effects(sc, args) is sc


def test_with_effects_for_another_command():
    """What `fxsmc system build` calls: the scenario with the flags, or one line naming them."""
    p = argparse.ArgumentParser()
    effect_options.add_arguments(p)
    sc = Scenario(law="CTC", duration_s=1.0)
    got = effect_options.with_effects(sc, p.parse_args(["--delay-steps", "1", "--noise-q",
                                                        "1e-5", "--encoder-counts", "4096"]))
    assert (got.delay_steps, got.noise_q, got.encoder_counts, got.law) == (1, 1e-5, 4096, "CTC")
    with pytest.raises(UsageError, match=r"^--encoder-counts: must be an integer >= 2 "
                                         r"\(counts per revolution\), got 0$"):
        effect_options.with_effects(sc, p.parse_args(["--encoder-counts", "0"]))
    assert set(effect_options.FLAGS) == {"--substep", "--delay-steps", "--noise-q",
                                         "--noise-dq", "--noise-seed", "--encoder-counts"}


def _config() -> dict:
    c = load_config("workflows/smoke.yaml")
    c["studies"] = {"paper_case": c["studies"]["paper_case"]}
    return c


def test_config_keys_per_study_and_in_defaults_name_their_runs():
    c = _config()
    base = {"laws": ["FxNTSMC"], "params": ["paper"], "ics": ["paper"], "scales": [0.2]}
    c["studies"].update({
        "delay": {**base, "delay_steps": 2},
        "noise": {**base, "noise_q": 1e-5, "noise_dq": 1e-3},
        "encoder": {**base, "encoder_counts": 4096},
        "h": {**base, "step_s": 0.002, "substep_s": 1e-4},
        "h_default": {**base, "step_s": 0.001},     # the defaults' h: the paper runs
    })
    runs = check_config(c, SCHEMA)
    assert set(runs) == {
        "FxNTSMC/paper/paper/s0.2", "NFTSMC2/paper/paper/s0.2",
        "FxNTSMC/paper-delay_steps2/paper/s0.2",
        "FxNTSMC/paper-noise_q1e-05-noise_dq0.001/paper/s0.2",
        "FxNTSMC/paper-encoder_counts4096/paper/s0.2",
        "FxNTSMC/paper-step_s0.002-substep_s0.0001/paper/s0.2"}
    assert runs["FxNTSMC/paper/paper/s0.2"].studies == ("paper_case", "h_default")
    assert runs["FxNTSMC/paper-step_s0.002-substep_s0.0001/paper/s0.2"].scenario.substeps == 20
    assert runs["FxNTSMC/paper-delay_steps2/paper/s0.2"].scenario.delay_steps == 2
    # today's config: no key, no label: the same runs as before
    plain = check_config(_config(), SCHEMA)
    assert set(plain) == {"FxNTSMC/paper/paper/s0.2", "NFTSMC2/paper/paper/s0.2"}
    assert all(not r.scenario.effects_on for r in plain.values())
    # in defaults: every run has it
    d = _config()
    d["defaults"]["noise_q"] = 1e-4
    assert set(check_config(d, SCHEMA)) == {"FxNTSMC/paper-noise_q0.0001/paper/s0.2",
                                            "NFTSMC2/paper-noise_q0.0001/paper/s0.2"}


def test_the_config_check_names_each_bad_effect_on_a_line_of_its_own():
    c = _config()
    c["studies"]["impl"] = {"laws": ["FxNTSMC"], "params": ["paper"], "ics": ["paper"],
                            "scales": [0.2], "delay_steps": -1, "noise_q": -2.0,
                            "encoder_counts": 1, "noise_seed": 2 ** 63, "substep_s": 0.0}
    c["defaults"]["noise_dq"] = "x"
    with pytest.raises(SweepError) as err:
        check_config(c, SCHEMA)
    assert err.value.problems == [
        "config defaults.noise_dq: 'x' is not of type 'number'",
        "config studies.impl.delay_steps: -1 is less than the minimum of 0",
        "config studies.impl.encoder_counts: 1 is less than the minimum of 2",
        "config studies.impl.noise_q: -2.0 is less than the minimum of 0",
        "config studies.impl.noise_seed: 9223372036854775808 is greater than the maximum of "
        "9223372036854775807",
        "config studies.impl.substep_s: 0.0 is less than or equal to the minimum of 0"]
    # what the schema cannot say: the substep must divide the study's step
    c = _config()
    c["studies"]["impl"] = {"laws": ["FxNTSMC", "NFTSMC2"], "params": ["paper"],
                            "ics": ["paper"], "scales": [0.2], "step_s": 0.001,
                            "substep_s": 3e-4, "delay_steps": 1.5}
    with pytest.raises(SweepError) as err:
        check_config(c, SCHEMA)
    assert err.value.problems == [
        "config studies.impl.delay_steps: 1.5 is not of type 'integer'"]
    c["studies"]["impl"]["delay_steps"] = 1
    with pytest.raises(SweepError) as err:
        check_config(copy.deepcopy(c), SCHEMA)
    assert err.value.problems == [
        "studies.impl.substep_s: 0.0003 does not divide step_s 0.001 into a whole number of "
        "substeps (step_s / substep_s = 3.33333333333)"]


def test_a_negative_list_in_exponent_form_is_a_value(tmp_path):
    """`--tau-ext-cubic -2.2e0,-4.2,3.2` reaches the run (argparse alone refuses it)."""
    out = tmp_path / "run.mcap"
    assert main([*RUN, "--tau-ext-cubic", "-2.2e0,-4.2,3.2", "--out", str(out)]) == 0
    assert read_metadata(out)["fxsmc.run"]["scenario"]["tau_ext_cubic_nm"] == [-2.2, -4.2, 3.2]


def test_system_build_names_a_negative_sigma_in_exponent_form(tmp_path, capsys):
    out = tmp_path / "sys"
    assert main(["system", "build", "--law", "NFTSMC1", "--noise-q", "-1e-3", "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--noise-q" in err and "-0.001" in err, err
    assert not out.exists()
