"""Errors that help: a refusal says what the thing should have been (never a placeholder such as
``<file>``, ``-`` or ``<toml>``), offers the name that was probably meant, and a misspelled
required key names what was written as well as what is missing."""

from __future__ import annotations

import pytest

from raptar_twin.errors import did_you_mean, unknown_choice
from raptar_twin.scenario.loader import shipped_scenario_names

from ..cli_helpers import run_cli

PLACEHOLDERS = (": -:", "<file>", "<toml>", "<file system>")


def _one_line(result) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert not any(p in lines[0] for p in PLACEHOLDERS), lines[0]
    return lines[0]


def test_did_you_mean_offers_the_close_name_only():
    assert did_you_mean("risr", ["riser", "absorbers"]) == " (did you mean 'riser'?)"
    assert did_you_mean("table4_5cm_10dg", shipped_scenario_names()) == \
        " (did you mean 'table4_5cm_10deg'?)"
    assert did_you_mean("bumper", ["riser", "absorbers"]) == ""
    assert unknown_choice("planner", "RRTconect", ["RRTConnect", "PRM"]) == \
        "unknown planner 'RRTconect' (did you mean 'RRTConnect'?); valid choices: PRM, RRTConnect"


def test_a_mistyped_shipped_scenario_name_offers_the_right_one(tmp_path):
    line = _one_line(run_cli("validate", "table4_5cm_10dg", cwd=tmp_path))
    assert line.startswith("error: table4_5cm_10dg: no such scenario file or shipped scenario "
                           "name (did you mean 'table4_5cm_10deg'?); shipped scenarios: ")


def test_a_missing_profile_and_a_broken_one_say_what_they_should_be(tmp_path):
    line = _one_line(run_cli("run", "table4_8cm_20deg", "--profile", "nope.toml", "--out",
                             tmp_path / "run", cwd=tmp_path))
    assert line.startswith("error: nope.toml: no such profile file")
    (tmp_path / "bad.toml").write_text("kind = [")
    line = _one_line(run_cli("run", "table4_8cm_20deg", "--profile", "bad.toml", "--out",
                             tmp_path / "run", cwd=tmp_path))
    assert line.startswith("error: bad.toml: not a valid TOML profile file: ")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("edit,expected", [
    (("dphi_deg", "dphi_dge"), "grid.shells[0].dphi_deg: missing required field; the table has "
     "'dphi_dge', unknown here: a misspelling of 'dphi_deg'?"),
    (("riser = ", "risr = "), "rig.risr: unknown field (did you mean 'riser'?); valid fields "
     "here: "),
    (("[grid]", "[grd]"), "grd: unknown field (did you mean 'grid'?)"),
])
def test_a_misspelled_key_is_named_with_the_one_meant(tmp_path, edit, expected):
    from raptar_twin.scenario.loader import resolve_scenario_path

    text = resolve_scenario_path("table4_8cm_20deg").read_text()
    assert edit[0] in text
    path = tmp_path / "typo.toml"
    path.write_text(text.replace(*edit, 1))
    line = _one_line(run_cli("validate", path))
    assert line.startswith(f"error: {path}: {expected}"), line
