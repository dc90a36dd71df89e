"""The result of a verification: checks with a status and the evidence behind it.

A check is ``passed`` only on evidence independent of the design: verification points the design did not
constrain, a grid fine enough for what it checks, the plants' pole count at z = 1 read from the data (or
a state-space model). A check that could not be decided on such evidence is ``unverified``, never
``passed``; a check whose evidence shows a violation is ``failed``.

A check says what it is in a machine-readable :class:`CheckKind` and what it covers (the H-infinity
constraint's name, the acting channels): whoever needs one check of a verification finds it by these,
never by words in its name, which are for people.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class CheckStatus(enum.Enum):
    PASSED = "passed"
    FAILED = "failed"
    UNVERIFIED = "unverified"

    @property
    def word(self) -> str:
        """The console word: ``pass``, ``FAIL``, ``UNVERIFIED``."""
        return {"passed": "pass", "failed": "FAIL", "unverified": "UNVERIFIED"}[self.value]


class CheckKind(enum.Enum):
    """What a check checks; its value is the record's ``kind``."""

    HINF = "hinf"  # an H-infinity bound on the verification grid (frdsynth.verify.bounds)
    STABILITY_EIGENVALUES = "stability-eigenvalues"  # closed-loop eigenvalues of state-space models
    STABILITY_WINDING = "stability-winding"  # the winding number on measured points (frdsynth.verify.winding)
    LEARNING_CONVERGENCE = "learning-convergence"  # a periodic learning table converges


@dataclass(frozen=True)
class Check:
    """One independent check.

    ``status``: a :class:`CheckStatus` (``True``/``False`` are accepted as passed/failed for checks whose
    evidence is a model, e.g. closed-loop eigenvalues); ``detail``: one line for people; ``evidence``:
    the numbers behind the status (points, independent points, pole count used, ...), JSON-ready;
    ``kind``: the :class:`CheckKind` (None: a check made by hand); ``constraint``: the name of the
    H-infinity constraint checked; ``actuators``: the channels acting in the loop checked (None: all, or
    every subset the check names).
    """

    name: str
    status: CheckStatus
    detail: str
    evidence: dict = field(default_factory=dict)
    kind: CheckKind | None = None
    constraint: str | None = None
    actuators: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.status, bool):
            object.__setattr__(self, "status", CheckStatus.PASSED if self.status else CheckStatus.FAILED)
        elif not isinstance(self.status, CheckStatus):
            object.__setattr__(self, "status", CheckStatus(self.status))

    @property
    def passed(self) -> bool:
        return self.status is CheckStatus.PASSED

    def as_dict(self) -> dict:
        return {"name": self.name, "kind": None if self.kind is None else self.kind.value,
                "status": self.status.value, "passed": self.passed, "detail": self.detail,
                "evidence": dict(self.evidence)}


@dataclass(frozen=True)
class Verification:
    """All checks of one design. ``status``: failed if any check failed, else unverified if any is
    unverified, else passed; ``passed`` is true only when every check passed."""

    checks: tuple[Check, ...]

    @property
    def status(self) -> CheckStatus:
        if not self.checks:
            return CheckStatus.UNVERIFIED
        if any(c.status is CheckStatus.FAILED for c in self.checks):
            return CheckStatus.FAILED
        if any(c.status is CheckStatus.UNVERIFIED for c in self.checks):
            return CheckStatus.UNVERIFIED
        return CheckStatus.PASSED

    @property
    def passed(self) -> bool:
        return self.status is CheckStatus.PASSED

    def of_kind(self, kind: CheckKind) -> list[Check]:
        """The checks of ``kind``, in order."""
        return [c for c in self.checks if c.kind is kind]

    def failures(self) -> list[Check]:
        """The failed checks, then the unverified ones."""
        return ([c for c in self.checks if c.status is CheckStatus.FAILED]
                + [c for c in self.checks if c.status is CheckStatus.UNVERIFIED])

    def summary(self) -> str:
        return "; ".join(f"{c.name}: {c.status.word} ({c.detail})" for c in self.checks)

    def as_dict(self) -> dict:
        return {"status": self.status.value, "passed": self.passed, "checks": [c.as_dict() for c in self.checks]}
