"""One line, never a traceback: input that used to crash the tool is refused in one line
naming its file and field, through the command line as a user meets it, and every file that
existed before (inputs, runs, baselines) is byte-identical afterwards.

The classes: TOML nested thousands deep (scenario, profile, station file); a far-field export
with only its header; a pattern file that is not UTF-8 (validate, plan and run alike); a
baseline index of the wrong shape, and ``check --accept`` over an unreadable one (which it
replaces, saying so); a station naming no arm; an analyzer that cannot be opened (no resume
hint for a run directory that was never made)."""

from __future__ import annotations

import json
import shutil

import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.toml_table import MAX_NESTING, load_toml

from ..cli_helpers import run_cli, small_scenario
from ..conftest import scenario_path
from ..refusal_checks import assert_one_line, assert_untouched, tree_hashes

SCENARIO = "table4_8cm_20deg"
DEEP = 3000


def _deep_array(depth: int) -> str:
    return "[" * depth + "]" * depth


def _scenario_with(tmp_path, extra: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(scenario_path(SCENARIO).read_text().replace("[rig]", f"{extra}\n\n[rig]"))
    return path


# --- TOML nested thousands deep -----------------------------------------------------------------

@pytest.mark.parametrize("command", ["validate", "plan", "run"])
def test_a_scenario_nested_3000_deep_is_one_line(tmp_path, command):
    path = _scenario_with(tmp_path, f"[analysis]\nx = {_deep_array(DEEP)}")
    out = ("--out", tmp_path / "run") if command == "run" else ()
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli(command, path, *out), f"{path}: nested too deep")
    assert not (tmp_path / "run").exists()
    assert_untouched(before, tmp_path)


def test_dotted_keys_and_inline_tables_nested_deep_are_one_line(tmp_path):
    dotted = _scenario_with(tmp_path, "[analysis]\n" + ".".join(["k"] * 400) + " = 1", "d.toml")
    inline = _scenario_with(tmp_path, "[analysis]\nx = " + "{a = " * 600 + "1" + "}" * 600,
                            "i.toml")
    before = tree_hashes(tmp_path)
    for path in (dotted, inline):
        assert_one_line(run_cli("validate", path), f"{path}: nested too deep")
    assert_untouched(before, tmp_path)


def test_nesting_is_allowed_up_to_its_limit_and_refused_one_level_past_it():
    assert load_toml("x = " + _deep_array(MAX_NESTING - 1), "f.toml") == {
        "x": _nested_list(MAX_NESTING - 1)}
    with pytest.raises(ScenarioError, match="nested too deep"):
        load_toml("x = " + _deep_array(MAX_NESTING), "f.toml")


def _nested_list(depth: int):
    value: list = []
    for _ in range(depth - 1):
        value = [value]
    return value


def test_a_profile_nested_3000_deep_is_one_line(tmp_path):
    profile = tmp_path / "profile.toml"
    profile.write_text(f"x = {_deep_array(DEEP)}\n")
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("run", SCENARIO, "--profile", profile, "--out", tmp_path / "run"),
                    f"{profile}: nested too deep")
    assert not (tmp_path / "run").exists()
    assert_untouched(before, tmp_path)


@pytest.mark.parametrize("command", [("station",), ("run", SCENARIO)])
def test_a_station_file_nested_3000_deep_is_one_line(tmp_path, command):
    station = tmp_path / "station.toml"
    station.write_text(f"robot = {_deep_array(DEEP)}\n")
    out = ("--out", tmp_path / "run") if command[0] == "run" else ()
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli(*command, "--station", station, *out),
                    f"{station}: nested too deep")
    assert_untouched(before, tmp_path)


# --- pattern and reference files ----------------------------------------------------------------

HEADERS = {
    "hfss.csv": '"Freq [GHz]","Phi [deg]","Theta [deg]","dB(RealizedGainTotal) []"\n',
    "hfss_nofreq.csv": '"Phi [deg]","Theta [deg]","dB(GainTotal) []"\n',
    "cst.txt": "Theta [deg.]  Phi [deg.]  Abs(Gain)[dBi   ]\n" + "-" * 40 + "\n",
    "pattern.csv": "theta_deg,phi_deg,gain_dbi\n",
}


@pytest.mark.parametrize("name", sorted(HEADERS))
def test_an_export_with_only_its_header_is_one_line(finished_8cm, tmp_path, name):
    run = tmp_path / "run"
    shutil.copytree(finished_8cm, run)
    export = tmp_path / name
    export.write_text(HEADERS[name])
    scenario = _scenario_with(tmp_path, f'[rf]\ndut_pattern_file = "{export}"')
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("report", run, "--reference", export),
                    f"{export}: line 2: no data rows after the header")
    assert_one_line(run_cli("validate", scenario), f"{export}: line 2: no data rows")
    assert_untouched(before, tmp_path)


@pytest.mark.parametrize("command", ["validate", "plan", "run"])
def test_a_pattern_file_that_is_not_utf8_is_refused_alike_by_validate_plan_and_run(
        tmp_path, command):
    pattern = tmp_path / "dut.csv"
    pattern.write_bytes(b"theta_deg,phi_deg,gain_dbi\n0,0,\xff\xfe\n")
    scenario = _scenario_with(tmp_path, '[rf]\ndut_pattern_file = "dut.csv"')
    out = ("--out", tmp_path / "run") if command == "run" else ()
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli(command, scenario, *out),
                    f"{pattern}: pattern: not UTF-8 text: invalid start byte at byte 31")
    assert not (tmp_path / "run").exists()
    assert_untouched(before, tmp_path)


def test_a_missing_pattern_file_is_refused_by_validate_as_by_run(tmp_path):
    scenario = _scenario_with(tmp_path, '[rf]\ndut_pattern_file = "nowhere.csv"')
    before = tree_hashes(tmp_path)
    for command in (("validate",), ("run", "--out", str(tmp_path / "run"))):
        assert_one_line(run_cli(command[0], scenario, *command[1:]),
                        f"{tmp_path / 'nowhere.csv'}: pattern: file not found")
    assert_untouched(before, tmp_path)


# --- baselines ----------------------------------------------------------------------------------

@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(small_scenario("small"))
    return path


@pytest.mark.parametrize("index,field", [
    ({"scenarios": ["small"]}, "scenarios: must be an object"),
    ({"scenarios": {"small": 3}}, "scenarios: must be an object"),
    (["small"], "scenarios: must be an object"),
    ("garbage{", "unreadable baseline index"),
    ("[" * DEEP, "unreadable baseline index"),
])
def test_a_baseline_index_of_the_wrong_shape_is_one_line(tmp_path, small, index, field):
    baseline = tmp_path / "baseline"
    (baseline / "small").mkdir(parents=True)
    (baseline / "small" / "journal.jsonl").write_text("")
    text = index if isinstance(index, str) else json.dumps(index)
    (baseline / "baseline.json").write_text(text)
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("check", small, "--out", tmp_path / "check", "--baseline", baseline),
                    f"{baseline / 'baseline.json'}: {field}")
    assert not (tmp_path / "check").exists()  # refused before anything ran
    assert_untouched(before, tmp_path)


def test_check_accept_replaces_an_unreadable_baseline_index_and_says_so(tmp_path, small):
    baseline = tmp_path / "baseline"
    baseline.mkdir()
    index = baseline / "baseline.json"
    index.write_text("garbage{")
    accepted = run_cli("check", small, "--out", tmp_path / "c1", "--baseline", baseline,
                       "--accept")
    assert accepted.returncode == 0, accepted.stderr
    assert f"note: {index}: unreadable baseline index" in accepted.stderr
    assert "--accept replaces it" in accepted.stderr and "Traceback" not in accepted.stderr
    stored = json.loads(index.read_text())
    assert stored["scenarios"] == {"small": load_scenario(small).hash}
    # The repaired baseline is a baseline: the same scenario checks against it.
    checked = run_cli("check", small, "--out", tmp_path / "c2", "--baseline", baseline)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert "baseline.points_lost" in checked.stdout


# --- the station and the analyzer ---------------------------------------------------------------

@pytest.mark.parametrize("robot", ["franka://", "franka://:1337", "franka://10.0.0.2:1338",
                                   "franka://10.0.0.2/arm"])
def test_a_station_naming_no_usable_arm_is_refused_by_station_itself(tmp_path, robot):
    station = tmp_path / "station.toml"
    station.write_text(f'robot = "{robot}"\n')
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("station", "--station", station), f"{station}: robot: ")
    assert_one_line(run_cli("run", SCENARIO, "--robot", robot, "--out", tmp_path / "run"),
                    "<command line>: --robot: ")
    assert not (tmp_path / "run").exists()
    assert_untouched(before, tmp_path)


def test_a_station_naming_an_arm_is_accepted(tmp_path):
    station = tmp_path / "station.toml"
    station.write_text('robot = "franka://172.16.0.2"\n')
    result = run_cli("station", "--station", station)
    assert result.returncode == 0 and "franka://172.16.0.2" in result.stdout


def test_an_analyzer_that_cannot_be_opened_names_no_run_to_resume(tmp_path):
    out = tmp_path / "run"
    before = tree_hashes(tmp_path)
    # 256 is no IPv4 octet: the name cannot resolve, on any network, before anything is sent.
    line = assert_one_line(run_cli("run", SCENARIO, "--analyzer",
                                   "TCPIP0::256.1.1.1::5025::SOCKET", "--out", out),
                           "cannot open analyzer", f"no run directory was created at {out}",
                           code=3)
    assert "--resume" not in line and not out.exists()
    assert_untouched(before, tmp_path)


def test_a_resumed_run_whose_analyzer_fails_names_its_resume_command(finished_8cm, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished_8cm, run)
    # Drop the last point so the resume has something to measure.
    journal = run / "journal.jsonl"
    journal.write_text("".join(journal.read_text().splitlines(keepends=True)[:-1]))
    line = assert_one_line(run_cli("run", SCENARIO, "--resume", run, "--analyzer",
                                   "TCPIP0::256.1.1.1::5025::SOCKET"), code=3)
    assert f"raptar-twin run {SCENARIO} --resume {run}" in line

