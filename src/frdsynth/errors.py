"""The package's exceptions: one base class, built-in bases so callers can catch them naturally."""


class FrdsynthError(Exception):
    """Base class of every error frdsynth raises on purpose."""


class ValidationError(FrdsynthError, ValueError):
    """Input data, a file or a specification is malformed (shape, finiteness, units, names)."""


class InfeasibleError(FrdsynthError):
    """The specification admits no controller; the message names the constraint group."""


class SolverError(FrdsynthError, RuntimeError):
    """A numerical solver failed to return a usable solution."""


class VerificationError(FrdsynthError):
    """A designed controller failed an independent check (stability, H-infinity bounds)."""


class UnverifiedError(VerificationError):
    """No check failed, but at least one could not be decided on evidence independent of the design."""


class UnstableError(FrdsynthError):
    """A closed loop is unstable, so a simulation or an H2 prediction is meaningless."""
