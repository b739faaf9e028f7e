"""A plain (non-editable) wheel install works from an empty directory: assets, shipped scenarios
and the virtual PXA's pyvisa-sim description come from the installed package, not the checkout.

The wheel goes into a fresh virtual environment; its dependencies are borrowed from the test
environment's site-packages (without this checkout's editable hook), so nothing is downloaded.
"""

from __future__ import annotations

import json
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from ..conftest import REPO_ROOT

pytestmark = pytest.mark.slow  # builds a wheel and runs campaigns from it

BORROW = '''import site, sys
from pathlib import Path
deps = Path({deps!r})
sys.path.append(str(deps))
for pth in sorted(deps.glob("*.pth")):
    if "raptar" not in pth.name.lower():
        site.addpackage(str(deps), pth.name, None)
'''


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(root),
                    str(REPO_ROOT)], check=True, capture_output=True, text=True)
    wheel = next(root.glob("raptar_twin-*.whl"))
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    purelib = Path(subprocess.run([str(py), "-c", "import sysconfig; "
                                   "print(sysconfig.get_paths()['purelib'])"],
                                  check=True, capture_output=True, text=True).stdout.strip())
    deps = sysconfig.get_paths()["purelib"]
    (purelib / "_raptar_borrow_deps.py").write_text(BORROW.format(deps=deps))
    (purelib / "_raptar_borrow_deps.pth").write_text("import _raptar_borrow_deps\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "-q", str(wheel)], check=True, capture_output=True, text=True)
    return venv, wheel


def _cli(venv: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(venv / "bin" / "raptar-twin"), *args], capture_output=True,
                          text=True, cwd=cwd, timeout=900)


def test_wheel_holds_assets_scenarios_and_the_sim_description(wheel_env):
    import zipfile

    _, wheel = wheel_env
    names = set(zipfile.ZipFile(wheel).namelist())
    for expected in ("raptar_twin/assets/panda/panda.xml", "raptar_twin/assets/fixtures/horn.xml",
                     "raptar_twin/scenarios/table4_8cm_20deg.toml",
                     "raptar_twin/scenarios/selftest_corner_reflector.toml",
                     "raptar_twin/backends/pxa/sims/pxa.yaml"):
        assert expected in names, expected


def test_installed_package_runs_from_an_empty_directory(wheel_env, tmp_path):
    venv, _ = wheel_env
    work = tmp_path / "empty"
    work.mkdir()
    where = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import raptar_twin.assets as a, raptar_twin.scenarios as s; "
                            "print(a.__file__); print(s.__file__)"],
                           capture_output=True, text=True, cwd=work, check=True).stdout.split()
    assert all(p.startswith(str(venv)) for p in where), where

    validated = _cli(venv, work, "validate", "table4_8cm_20deg")
    assert validated.returncode == 0, validated.stderr
    run = _cli(venv, work, "run", "table4_8cm_20deg", "--out", str(tmp_path / "run"), "--json")
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["measured"] == 72 and (tmp_path / "run" / "run.rrd").is_file()
    selftest = _cli(venv, work, "selftest", "--out", str(tmp_path / "selftest"))
    assert selftest.returncode == 0, selftest.stdout + selftest.stderr
    assert "Traceback" not in run.stderr + selftest.stderr
    assert list(work.iterdir()) == []  # nothing was written into the working directory

