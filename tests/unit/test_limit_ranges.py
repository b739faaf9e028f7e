"""The scenario validator's range edges for every ``[recovery]``, dwell and ``[expect]`` limit:
the value at a bound is accepted, one just outside is refused with its exact one-line message
(and, through the real entry point, exit 2)."""

from __future__ import annotations

import pytest

import raptar_twin as rt
from raptar_twin.exit_codes import EXIT_BAD_INPUT

from ..cli_helpers import run_cli

GRID = """name = "edges"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
"""
ADAPTIVE = 'dwell = "adaptive"\n'

#: (section, extra lines, field, value at the bound, value just outside, the problem it names).
#: Bounds are open where the validator says ">" (0 s of dwell is no dwell), closed elsewhere.
EDGES = [
    ("recovery", "", "point_attempts", "1", "0", "must be >= 1, got 0"),
    ("recovery", "", "point_attempts", "10", "11", "must be <= 10, got 11"),
    ("recovery", "", "reacquire_invalid", "0", "-1", "must be >= 0, got -1"),
    ("recovery", "", "reacquire_invalid", "10", "11", "must be <= 10, got 11"),
    ("recovery", "", "reacquire_wait_s", "0.0", "-0.001", "must be >= 0.0, got -0.001"),
    ("recovery", "", "reacquire_wait_s", "3600.0", "3600.001",
     "must be <= 3600.0, got 3600.001"),
    ("acquisition", "", "dwell_s", "0.001", "0.0", "must be > 0.0, got 0.0"),
    ("acquisition", "", "dwell_s", "3600.0", "3600.001", "must be <= 3600.0, got 3600.001"),
    ("acquisition", ADAPTIVE, "dwell_min_s", "0.001", "0.0", "must be > 0.0, got 0.0"),
    ("acquisition", ADAPTIVE + "dwell_max_s = 3600.0\n", "dwell_min_s", "3600.0", "3600.001",
     "must be <= 3600.0, got 3600.001"),
    ("acquisition", ADAPTIVE + "dwell_min_s = 0.001\n", "dwell_max_s", "0.001", "0.0",
     "must be > 0.0, got 0.0"),
    ("acquisition", ADAPTIVE, "dwell_max_s", "3600.0", "3600.001",
     "must be <= 3600.0, got 3600.001"),
    ("acquisition", ADAPTIVE, "dwell_tolerance_db", "0.001", "0.0", "must be > 0.0, got 0.0"),
    ("acquisition", ADAPTIVE, "dwell_tolerance_db", "10.0", "10.001",
     "must be <= 10.0, got 10.001"),
    ("acquisition", ADAPTIVE, "dwell_stable_reads", "1", "0", "must be >= 1, got 0"),
    ("acquisition", ADAPTIVE, "dwell_stable_reads", "1000", "1001", "must be <= 1000, got 1001"),
    ("acquisition", ADAPTIVE, "dwell_poll_s", "0.01", "0.009", "must be >= 0.01, got 0.009"),
    ("acquisition", ADAPTIVE, "dwell_poll_s", "60.0", "60.001", "must be <= 60.0, got 60.001"),
    # the adaptive dwell's window: max may equal min, not fall below it
    ("acquisition", ADAPTIVE + "dwell_min_s = 2.0\n", "dwell_max_s", "2.0", "1.999",
     "must not be below acquisition.dwell_min_s (2)"),
    ("expect", "", "coverage_min", "0.0", "-0.001", "must be >= 0.0, got -0.001"),
    ("expect", "", "coverage_min", "1.0", "1.001", "must be <= 1.0, got 1.001"),
    ("expect", "", "repeat_mae_db_max", "0.001", "0.0", "must be > 0.0, got 0.0"),
    # a two-sided band may be a single value, not an inverted one
    ("expect", "", "max_prx_dbm", "[-30.0, -30.0]", "[-30.0, -30.001]",
     "band [-30.0, -30.001] has low above high"),
]
IDS = [f"{section}.{field}={outside}" for section, _, field, _, outside, _ in EDGES]


def scenario_file(tmp_path, section: str, extra: str, field: str, value: str):
    path = tmp_path / "edges.toml"
    path.write_text(f"{GRID}[{section}]\n{extra}{field} = {value}\n")
    return path


@pytest.mark.parametrize(("section", "extra", "field", "at", "outside", "problem"), EDGES,
                         ids=IDS)
def test_a_limit_at_its_bound_is_accepted_and_just_outside_refused(tmp_path, section, extra,
                                                                   field, at, outside, problem):
    accepted = rt.load_scenario(scenario_file(tmp_path, section, extra, field, at))
    assert accepted.name == "edges"
    path = scenario_file(tmp_path, section, extra, field, outside)
    with pytest.raises(rt.ScenarioError) as refused:
        rt.load_scenario(path)
    assert str(refused.value) == f"{path}: {section}.{field}: {problem}"


#: One refusal per section through the entry point: the same line, on stderr alone, exit 2.
CLI_EDGES = [EDGES[1], EDGES[5], EDGES[18], EDGES[22]]


@pytest.mark.parametrize(("section", "extra", "field", "at", "outside", "problem"), CLI_EDGES,
                         ids=[IDS[EDGES.index(e)] for e in CLI_EDGES])
def test_the_entry_point_refuses_just_outside_with_exit_2(tmp_path, section, extra, field, at,
                                                          outside, problem):
    path = scenario_file(tmp_path, section, extra, field, outside)
    result = run_cli("validate", path)
    assert result.returncode == EXIT_BAD_INPUT, result.stderr
    assert result.stderr == f"error: {path}: {section}.{field}: {problem}\n"
    assert result.stdout == ""
