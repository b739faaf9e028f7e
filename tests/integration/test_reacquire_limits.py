"""``[recovery] reacquire_invalid`` is how often a reading the validity check rejects is taken
again: exactly N times, each after ``reacquire_wait_s``, and then the last reading stands.

The DUT stops transmitting at point 2, the last, for long enough that its first three readings see only the
noise floor (``min_snr_db`` rejects them; the wait between readings is 10 s of lab time, the DUT
is off for 25 s). With N = 3 the fourth reading is measured; with N = 2, one fewer, the third
reading is journaled invalid; with N = 4, one more, the point is still measured on its fourth
reading (no extra reading is taken once one is valid). The silent point is the last one, so that
what is left of the DUT's silence after an exhausted point cannot reach a neighbour.
"""

from __future__ import annotations

import json
from itertools import pairwise

import pytest

from raptar_twin.exit_codes import EXIT_OK

from ..cli_helpers import run_cli, small_scenario

OFF_READINGS = 3  # readings that start while the DUT is off: at ~0, ~10 and ~20 s of 25 s
WAIT_S = 10.0


def reacquire_scenario(reacquire: int) -> str:
    return small_scenario(f"reacquire_{reacquire}", dphi_deg=120, tail=f"""\
min_snr_db = 6.0
[faults]
dut_off_at = [2]
dut_off_s = 25.0
[recovery]
reacquire_invalid = {reacquire}
reacquire_wait_s = {WAIT_S}
""")


@pytest.fixture(scope="module", params=[OFF_READINGS - 1, OFF_READINGS, OFF_READINGS + 1],
                ids=lambda n: f"reacquire_invalid={n}")
def reacquired(request, tmp_path_factory):
    reacquire = request.param
    root = tmp_path_factory.mktemp(f"reacquire{reacquire}")
    path = root / "reacquire.toml"
    path.write_text(reacquire_scenario(reacquire))
    run_dir = root / "run"
    result = run_cli("run", path, "--out", run_dir, "--no-rrd", "--json")
    records = [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines()]
    return reacquire, result, records


def test_a_rejected_reading_is_taken_again_exactly_as_often_as_allowed(reacquired):
    reacquire, result, records = reacquired
    assert result.returncode == EXIT_OK, result.stderr
    at_point = [r for r in records if r["index"] == 2]
    retries = min(reacquire, OFF_READINGS)
    final = "invalid" if reacquire < OFF_READINGS else "measured"
    assert [r["status"] for r in at_point] == ["fault"] * retries + [final], at_point
    for r in at_point[:-1]:
        assert r["reason"].endswith(f"acquiring again in {WAIT_S:g} s"), r["reason"]
    last = at_point[-1]
    if reacquire < OFF_READINGS:  # out of retries: the last reading stands, journaled invalid
        assert not last["valid"] and "no signal" in last["reason"], last
    else:
        assert last["valid"], last
    times = [r["lab_time_s"] for r in at_point]
    assert all(b - a >= WAIT_S for a, b in pairwise(times)), times


def test_the_neighbours_are_measured_once_and_valid(reacquired):
    _, _, records = reacquired
    for index in (0, 1):
        at = [r for r in records if r["index"] == index]
        assert [r["status"] for r in at] == ["measured"] and at[0]["valid"], at
