"""One error tree for raptar_twin.

Every error the tool raises on purpose derives from :class:`RaptarError`; the CLI maps
:class:`ScenarioError` to exit code 2, :class:`RobotFault` / :class:`InstrumentError` to 3 and
:class:`StorageError` (a full or failing disk) to 5.
Messages are one line and, where a choice was wrong, list the valid choices.
"""

from __future__ import annotations

from collections.abc import Iterable


class RaptarError(Exception):
    """Base class of every error raptar_twin raises deliberately."""


class ScenarioError(RaptarError):
    """A scenario (or other input file) is invalid: names the file, the field path and the problem."""

    def __init__(self, file: str, field: str, problem: str) -> None:
        self.file = str(file)
        self.field = field
        self.problem = problem
        # A problem of the whole file (missing, unreadable, not TOML) names no field: the
        # message says what the file should have been instead of printing a placeholder.
        where = "" if field in WHOLE_FILE_FIELDS else f"{field}: "
        super().__init__(f"{self.file}: {where}{problem}")


#: The ``field`` of a ScenarioError about a whole file rather than one of its fields.
WHOLE_FILE_FIELDS = frozenset({"", "-", "<file>", "<toml>"})


class PlanningFailure(RaptarError):
    """No collision-free joint path was found (after the fallback via home)."""


class InstrumentError(RaptarError):
    """The spectrum analyzer did not answer, answered malformed data, or reported an error.

    The scan controller retries the point after the analyzer's ``recover()`` (a new connection,
    the settings sent again); when that fails too the scan stops.
    """


class RobotFault(RaptarError):
    """The robot (real or twin) stopped: reflex, contact in the as-built world, lost connection.

    ``recoverable``: the backend's automatic error recovery may clear it and the point can be
    tried again (a reflex). A contact, a safety stop or a lost link stops the scan: someone has
    to look at the cell before it moves again.
    """

    def __init__(self, message: str, *, recoverable: bool = False) -> None:
        super().__init__(message)
        self.recoverable = recoverable


class StorageError(RaptarError):
    """The file system failed a write (full, quota, read-only, an I/O error): the environment
    failed, not the input. Names the file; a run stopped by it is resumed once space is freed."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ScanStopped(RaptarError):
    """The scan was asked to stop (a signal) and stopped between two points; resume continues it."""


class SafetyViolation(RobotFault):
    """The live safety shadow stopped a motion that came closer than the minimum clearance."""


class InvalidSetting(RaptarError, ValueError):
    """A library call was given a setting out of its range or not among its choices (the
    message names it); a ValueError too, for callers that catch that."""


def did_you_mean(value: object, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the choice closest to a mistyped ``value`` (a dropped,
    swapped or extra letter), or ``""`` when none is close."""
    import difflib  # only on the way to an error message

    close = difflib.get_close_matches(str(value), list(choices), n=1, cutoff=0.75)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_choice(what: str, value: object, choices: Iterable[str]) -> str:
    """Return a one-line message for a value that is not one of the valid choices."""
    choices = sorted(choices)
    return f"unknown {what} {value!r}{did_you_mean(value, choices)}; valid choices: " \
        + ", ".join(choices)


# Refusals of input that are also ValueErrors: code that catches ValueError around these calls
# (to name the file and field of the input) keeps working, and what nothing catches still
# reaches the user as a RaptarError.
class UnknownChoiceError(RaptarError, ValueError):
    """A name (planner, robot profile, impairment group) that is not one of the valid choices."""


class MeshFileError(RaptarError, ValueError):
    """A mesh file (STL or OBJ) cannot be used as a part of the cell."""


class PatternError(RaptarError, ValueError):
    """An antenna pattern table is unusable (not a finite, regular theta-phi grid)."""


class RecordFieldError(RaptarError, ValueError):
    """One field of a journal record is invalid: names the field and the problem."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


# The spectrum analyzer's refusals that are also ValueErrors: the driver catches ValueError around
# its parsers and validators to name the setting or the answer, and what nothing catches still
# reaches the user as a RaptarError.
class AnalyzerSettingError(RaptarError, ValueError):
    """An analyzer setting, driver option or dwell rule outside what it accepts (names it)."""


class MalformedAnswer(InstrumentError, ValueError):
    """An instrument answer (a number, a token, a trace) that is not a clean value."""


class InvalidArgument(RaptarError, ValueError):
    """A library call's argument is out of its range (a refusal a user can meet through a CLI
    flag); also a ValueError, so callers that catch ValueError keep working."""


class FieldModelError(RaptarError, ValueError):
    """A spherical-wave field model cannot give what was asked: a point inside its minimum sphere,
    or coefficients that do not describe the source asked of them."""
