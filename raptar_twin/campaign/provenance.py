"""How a run was made, for ``meta.json`` and the dataset's attributes.

What a reader needs to redo or distrust a run: the project's version and, when it runs from a
git checkout, the commit and whether the package's sources differ from it; the version of every
runtime dependency (the closure of the declared requirements); the command line or API call;
the host; and per session (the start and each resumption) the backends, the analyzer's
``*IDN?`` and the settings it read back after configuring, start and end time and the exit
status.

:class:`RunSession` is one process's entry in ``meta.json``'s ``sessions``. It writes nothing
until :meth:`RunSession.begin` (called once the run directory passed every refusal and its
journal is open), so a refused command leaves ``meta.json`` as it was. Its exit stays
``"running"`` until :meth:`RunSession.end`; a process that was killed leaves it so, which
``status`` reports as ``"killed"`` once no process holds the run directory
(:mod:`~raptar_twin.campaign.run_lock`).
"""

from __future__ import annotations

import functools
import logging
import os
import platform
import re
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

from raptar_twin.campaign.journal import load_meta
from raptar_twin.campaign.stop_request import Terminated, stop_exit_code
from raptar_twin.errors import (
    InstrumentError,
    RobotFault,
    ScanStopped,
    ScenarioError,
    StorageError,
)
from raptar_twin.exit_codes import (
    EXIT_BAD_INPUT,
    EXIT_ENVIRONMENT,
    EXIT_FAULT,
    EXIT_OK,
    EXIT_OTHER,
    EXIT_SIGINT,
)
from raptar_twin.files import write_json_atomic
from raptar_twin.records import utc_now_iso
from raptar_twin.run_layout import RunLayout

log = logging.getLogger(__name__)

DISTRIBUTION = "raptar-twin"
#: Exit statuses a session records; "running" until the process records its end.
EXIT_STATUSES = ("running", "finished", "stopped", "fault", "bad_input", "environment", "error")
#: The CLI's exit code for each outcome (docs/architecture.md, CLI contract).
EXIT_CODES = {"finished": EXIT_OK, "bad_input": EXIT_BAD_INPUT, "fault": EXIT_FAULT,
              "environment": EXIT_ENVIRONMENT, "error": EXIT_OTHER}
#: A checkout's dirty flag looks only at what the installed package is built from.
_PACKAGE_PATHS = ("raptar_twin", "assets", "scenarios", "pyproject.toml")
GIT_TIMEOUT_S = 5.0
_REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?")
_EXTRA_MARKER = re.compile(r"""extra\s*==\s*['"]([^'"]+)['"]""")


# --- the software ------------------------------------------------------------------------------

def _normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirements(name: str, extras: frozenset[str],
                  lines: Sequence[str] | None = None) -> list[tuple[str, frozenset[str], bool]]:
    """(name, extras, conditional) of each requirement of the installed distribution ``name``
    (or of ``lines``) that applies: unconditional ones, and those of the requested ``extras``.
    ``conditional``: behind an environment marker (absent when the marker does not hold here)."""
    from importlib import metadata  # here: reading a run's status starts without it

    out = []
    for line in (metadata.requires(name) or ()) if lines is None else lines:
        requirement, _, marker = line.partition(";")
        m = _REQUIREMENT.match(requirement)
        if m is None:
            continue
        extra = _EXTRA_MARKER.search(marker)
        if extra is not None and _normalized(extra.group(1)) not in extras:
            continue
        wanted = frozenset(_normalized(e) for e in (m.group(2) or "").split(",") if e.strip())
        out.append((m.group(1), wanted, bool(marker.strip()) and extra is None))
    return out


@functools.lru_cache(maxsize=1)
def _dependency_versions() -> tuple[tuple[str, str], ...]:
    from importlib import metadata

    found: dict[str, str] = {}
    seen: set[tuple[str, frozenset[str]]] = set()
    pending: list[tuple[str, frozenset[str], bool]] = [(DISTRIBUTION, frozenset(), False)]
    # An editable install's metadata is as old as the install: a checkout's pyproject.toml
    # declares what the code now needs.
    pending += _requirements(DISTRIBUTION, frozenset(), _checkout_requirements())
    while pending:
        name, extras, conditional = pending.pop()
        key = (_normalized(name), extras)
        if key in seen:
            continue
        seen.add(key)
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            if not conditional:  # a marker that does not hold here is not a missing package
                found.setdefault(_normalized(name), "not installed")
            continue
        found[_normalized(name)] = version
        pending.extend(_requirements(name, extras))
    return tuple(sorted(found.items()))


def _checkout_requirements() -> list[str]:
    import tomllib

    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    try:
        project = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project", {})
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return []
    if _normalized(str(project.get("name", ""))) != DISTRIBUTION:
        return []
    return [str(r) for r in project.get("dependencies", ())]


def versions() -> dict[str, str]:
    """Python, the platform, raptar-twin and every runtime dependency, recursively (the
    declared requirements of the installed distribution and theirs; an extra such as
    ``dask[distributed]`` brings its own), by normalized distribution name."""
    return {"python": sys.version.split()[0], "platform": platform.platform(),
            **dict(_dependency_versions())}


def project_source(root: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """raptar-twin's version and where it runs from: in a git checkout (``root``, by default
    the folder above the package) its commit and ``dirty`` (the package's sources differ from
    it; None when git cannot tell), otherwise an installed package."""
    from raptar_twin import __version__

    if root is None:
        return dict(_own_source())
    return {"version": __version__, **_git_state(Path(root))}


@functools.lru_cache(maxsize=1)
def _own_source() -> tuple[tuple[str, Any], ...]:
    return tuple(project_source(Path(__file__).resolve().parents[2]).items())


def _git_state(root: Path) -> dict[str, Any]:
    git_dir = root / ".git"
    if not git_dir.exists():
        return {"source": "installed package"}
    commit = _head_commit(git_dir)
    if commit is None:
        return {"source": f"checkout at {root}", "git_commit": None, "dirty": None}
    return {"source": f"checkout at {root}", "git_commit": commit, "dirty": _dirty(root)}


def _linked_git_dirs(git_dir: Path) -> tuple[Path, Path] | None:
    """(the checkout's own git directory, the repository's common one): the same for a plain
    checkout; for a linked worktree (``.git`` is a file ``gitdir: PATH``) its own directory,
    which holds HEAD, and the main repository's, which holds the refs."""
    if git_dir.is_dir():
        return git_dir, git_dir
    try:
        link = git_dir.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError):
        return None
    if not link.startswith("gitdir: "):
        return None
    own = (git_dir.parent / link[8:].strip()).resolve()
    try:
        common = (own / (own / "commondir").read_text(encoding="utf-8").strip()).resolve()
    except OSError:
        common = own
    return own, common


def _head_commit(git_dir: Path) -> str | None:
    """HEAD's commit read from the repository's files (no git process): a detached HEAD, a
    loose ref or a packed one, in a checkout or a linked worktree; None for an unborn branch."""
    dirs = _linked_git_dirs(git_dir)
    if dirs is None:
        return None
    own, common = dirs
    try:
        head = (own / "HEAD").read_text(encoding="utf-8").strip()
    except OSError:
        return None
    if not head.startswith("ref: "):
        return head if re.fullmatch(r"[0-9a-f]{40,64}", head) else None
    ref = head[5:].strip()
    for directory in dict.fromkeys((own, common)):
        try:
            return (directory / ref).read_text(encoding="utf-8").strip()
        except OSError:
            pass
    try:
        packed = (common / "packed-refs").read_text(encoding="utf-8")
    except OSError:
        return None
    for line in packed.splitlines():
        sha, _, name = line.partition(" ")
        if name.strip() == ref:
            return sha
    return None


def _dirty(root: Path) -> bool | None:
    """Uncommitted changes to tracked package files; None without git or when it is slow."""
    paths = [p for p in _PACKAGE_PATHS if (root / p).exists()]
    try:
        # Read-only: without optional locks git does not refresh the index (and take its lock
        # under someone's commit in the same checkout).
        out = subprocess.run(["git", "--no-optional-locks", "-C", str(root), "status",
                              "--porcelain", "--untracked-files=no", "--", *paths],
                             capture_output=True, text=True, timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return bool(out.stdout.strip()) if out.returncode == 0 else None


# --- the invocation ----------------------------------------------------------------------------

def command_line_invocation(argv: Sequence[str], program: str = "raptar-twin") -> dict[str, Any]:
    """What a command line that starts a run records: the words as typed, and where."""
    return {"command_line": [program, *map(str, argv)], "cwd": os.getcwd()}


def api_invocation(function: str, arguments: Mapping[str, Any]) -> dict[str, Any]:
    """What an API call that starts a run records: the function and its arguments (values
    that are not JSON scalars as their text)."""
    return {"api": function, "arguments": {k: _jsonable(v) for k, v in arguments.items()},
            "cwd": os.getcwd()}


def _jsonable(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return str(value)


# --- a session ---------------------------------------------------------------------------------

def analyzer_record(analyzer: Any) -> dict[str, Any]:
    """The analyzer's ``*IDN?`` and the settings it reports (read back after configuring); an
    instrument that cannot answer is recorded with its error, not fatal to the run."""
    out: dict[str, Any] = {}
    for key, read in (("idn", analyzer.identify), ("settings", analyzer.read_settings)):
        try:
            value = read()
        except InstrumentError as exc:
            out[f"{key}_error"] = str(exc)
            continue
        out[key] = asdict(value) if is_dataclass(value) else value
    return out


def exit_of(exc: BaseException | None, stop: object = None,
            measured: bool = True) -> dict[str, Any]:
    """The exit a session records: status, the CLI's exit code, and the message. ``stop``: the
    scan's stop request (a :class:`~raptar_twin.campaign.stop_request.StopRequest` names the
    exit code of the stop)."""
    if exc is None:
        return {"status": "finished", "exit_code": EXIT_OK if measured else EXIT_OTHER}
    if isinstance(exc, (ScanStopped, KeyboardInterrupt, Terminated)):
        code = stop_exit_code(exc, stop)
        if code is None and isinstance(exc, KeyboardInterrupt):
            code = EXIT_SIGINT
        return {"status": "stopped", "exit_code": code,  # None: an API caller's own stop
                "message": str(exc) or type(exc).__name__}
    status = ("fault" if isinstance(exc, (RobotFault, InstrumentError))
              else "environment" if isinstance(exc, StorageError)
              else "bad_input" if isinstance(exc, (ScenarioError, OSError)) else "error")
    return {"status": status, "exit_code": EXIT_CODES[status],
            "message": f"{type(exc).__name__}: {exc}"}


class RunSession:
    """This process's entry in ``meta.json``'s ``sessions`` (see the module docstring)."""

    def __init__(self, invocation: Mapping[str, Any]) -> None:
        self.invocation = dict(invocation)
        self.run_dir: Path | None = None
        self.index: int | None = None

    def entry(self, kind: str, backends: Mapping[str, Any], points_done: int) -> dict[str, Any]:
        """The session's first form: what runs, on what, started when, still running."""
        return {"kind": kind, "started_utc": utc_now_iso(), "ended_utc": None,
                "exit": {"status": "running"}, "invocation": self.invocation,
                "project": project_source(), "versions": versions(), "host": platform.node(),
                "pid": os.getpid(), "backends": dict(backends), "points_done_before": points_done}

    def begun_with(self, run_dir: Path, meta: Mapping[str, Any]) -> None:
        """A new run whose meta.json (written by the journal) holds this session first."""
        self.run_dir, self.index = Path(run_dir), len(meta["sessions"]) - 1

    def begin_resumption(self, run_dir: Path, backends: Mapping[str, Any],
                         points_done: int) -> None:
        """Append this resumption to the run's sessions (after every refusal)."""
        meta = load_meta(run_dir)
        sessions = list(meta.get("sessions") or ())
        sessions.append(self.entry("resume", backends, points_done))
        self._write(Path(run_dir), meta | {"sessions": sessions, "ended_utc": None,
                                           "exit": {"status": "running"}})
        self.run_dir, self.index = Path(run_dir), len(sessions) - 1

    def record_analyzer(self, analyzer: Any) -> None:
        """The session's analyzer: its ``*IDN?`` and the settings it reads back."""
        if self.run_dir is not None:
            self._update_entry({"analyzer": analyzer_record(analyzer)})

    def end(self, exit_record: Mapping[str, Any]) -> None:
        """Record how the session ended (in the session and as the run's latest exit)."""
        if self.run_dir is None:
            return  # refused before the run directory was touched: nothing to record
        ended = utc_now_iso()
        self._update_entry({"ended_utc": ended, "exit": dict(exit_record)},
                           {"ended_utc": ended, "exit": dict(exit_record)})
        log.info("%s: session %d ended: %s", self.run_dir, self.index, exit_record["status"])

    def _update_entry(self, fields: Mapping[str, Any],
                      top: Mapping[str, Any] | None = None) -> None:
        if self.run_dir is None or self.index is None:
            return
        meta = load_meta(self.run_dir)
        sessions = list(meta.get("sessions") or ())
        if self.index >= len(sessions):
            raise ScenarioError(str(RunLayout(self.run_dir).meta), "sessions",
                                f"session {self.index} is missing (edited while running?)")
        sessions[self.index] = {**sessions[self.index], **fields}
        self._write(self.run_dir, meta | {"sessions": sessions, **(top or {})})

    @staticmethod
    def _write(run_dir: Path, meta: Mapping[str, Any]) -> None:
        write_json_atomic(RunLayout(run_dir).meta, dict(meta))


def last_exit(meta: Mapping[str, Any]) -> dict[str, Any] | None:
    """The exit the run's last session recorded (None for a run made before sessions)."""
    sessions = meta.get("sessions") or ()
    return dict(sessions[-1].get("exit") or {}) if sessions else None
