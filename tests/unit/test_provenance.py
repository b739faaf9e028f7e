"""How a run was made: the project's source (a real git repository made here), the dependency
closure against the declared requirements, exit statuses, and a session that writes nothing
before it has begun."""

from __future__ import annotations

import re
import shutil
import subprocess
import threading
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import raptar_twin
from raptar_twin.campaign import provenance
from raptar_twin.campaign.stop_request import StopRequest
from raptar_twin.errors import InstrumentError, RobotFault, ScanStopped, ScenarioError

REPO_ROOT = Path(__file__).resolve().parents[2]
needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                          text=True).stdout.strip()


@pytest.fixture
def checkout(tmp_path) -> Path:
    """A git repository laid out like the project, with one commit."""
    repo = tmp_path / "repo"
    (repo / "raptar_twin").mkdir(parents=True)
    (repo / "raptar_twin" / "mod.py").write_text("x = 1\n")
    (repo / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    _git(repo, "init", "-q", "-b", "main")
    _git(repo, "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "one")
    return repo


@needs_git
def test_a_checkout_names_its_commit_and_whether_the_package_differs(checkout):
    head = _git(checkout, "rev-parse", "HEAD")
    clean = provenance.project_source(checkout)
    assert clean["version"] == raptar_twin.__version__
    assert clean["git_commit"] == head and clean["dirty"] is False
    (checkout / "raptar_twin" / "mod.py").write_text("x = 2\n")
    assert provenance.project_source(checkout)["dirty"] is True
    (checkout / "raptar_twin" / "mod.py").write_text("x = 1\n")
    (checkout / "notes.txt").write_text("not part of the package\n")  # untracked, elsewhere
    assert provenance.project_source(checkout)["dirty"] is False


@needs_git
def test_the_commit_is_read_from_packed_refs_and_a_detached_head(checkout):
    head = _git(checkout, "rev-parse", "HEAD")
    _git(checkout, "pack-refs", "--all")
    assert not (checkout / ".git" / "refs" / "heads" / "main").exists()
    assert provenance.project_source(checkout)["git_commit"] == head
    _git(checkout, "checkout", "-q", "--detach")
    assert (checkout / ".git" / "HEAD").read_text().strip() == head
    assert provenance.project_source(checkout)["git_commit"] == head


def test_outside_a_checkout_it_is_an_installed_package(tmp_path):
    source = provenance.project_source(tmp_path)
    assert source == {"version": raptar_twin.__version__, "source": "installed package"}


@needs_git
def test_this_package_reports_the_repository_it_runs_from():
    if not (REPO_ROOT / ".git").exists():
        pytest.skip("not running from a git checkout")
    source = provenance.project_source()
    assert source["git_commit"] == _git(REPO_ROOT, "rev-parse", "HEAD")
    assert source["dirty"] in (True, False)


def _declared_runtime_requirements() -> list[str]:
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    return [re.match(r"[A-Za-z0-9._-]+", r).group(0) for r in project["dependencies"]]


def test_versions_cover_every_declared_dependency_and_theirs():
    versions = provenance.versions()
    declared = _declared_runtime_requirements()
    assert len(declared) >= 10
    for name in declared:
        key = re.sub(r"[-_.]+", "-", name).lower()
        assert versions[key] == metadata.version(name), name
    # the closure, not only the declared names: dask[distributed] brings distributed,
    # xarray brings pandas
    assert versions["distributed"] == metadata.version("distributed")
    assert versions["pandas"] == metadata.version("pandas")
    assert versions["raptar-twin"] == metadata.version("raptar-twin")
    assert "pytest" not in versions  # a test extra is not a runtime dependency
    assert versions["python"].count(".") == 2 and versions["platform"]


def test_exit_statuses_and_their_exit_codes():
    assert provenance.exit_of(None) == {"status": "finished", "exit_code": 0}
    assert provenance.exit_of(None, measured=False) == {"status": "finished", "exit_code": 1}
    stop = StopRequest()
    stop.set(143)
    stopped = provenance.exit_of(ScanStopped("stopped before point 3 on request"), stop)
    assert stopped == {"status": "stopped", "exit_code": 143,
                       "message": "stopped before point 3 on request"}
    assert provenance.exit_of(ScanStopped("x"), threading.Event())["exit_code"] is None
    assert provenance.exit_of(KeyboardInterrupt())["exit_code"] == 130
    fault = provenance.exit_of(RobotFault("contact"))
    assert fault["status"] == "fault" and fault["exit_code"] == 3
    assert "RobotFault: contact" in fault["message"]
    assert provenance.exit_of(InstrumentError("timeout"))["exit_code"] == 3
    assert provenance.exit_of(ScenarioError("f", "g", "bad"))["status"] == "bad_input"
    assert provenance.exit_of(ValueError("bug")) == {"status": "error", "exit_code": 1,
                                                     "message": "ValueError: bug"}


def test_a_session_that_never_began_writes_nothing(tmp_path):
    session = provenance.RunSession(provenance.api_invocation("f", {"out": tmp_path}))
    session.record_analyzer(object())  # not even asked: nothing has begun
    session.end(provenance.exit_of(ScenarioError("f", "g", "refused")))
    assert list(tmp_path.iterdir()) == []


def test_an_api_invocation_is_plain_json():
    inv = provenance.api_invocation("raptar_twin.run_campaign",
                                    {"out": Path("runs/x"), "seed": 3, "pair": (1, None)})
    assert inv["api"] == "raptar_twin.run_campaign"
    assert inv["arguments"] == {"out": "runs/x", "seed": 3, "pair": [1, None]}
