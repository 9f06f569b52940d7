"""Exceptions raised by the engine.

Hierarchy::

    EngineError (ValueError)
    ├── InvalidTrajectoryError   the observed array is unusable (shape, NaN, too short)
    ├── InvalidPrimitiveError    a primitive document or parameter set is inconsistent
    └── LibraryMismatchError     primitives and recording disagree (number of DOF, empty library)
"""

from __future__ import annotations


class EngineError(ValueError):
    """Base class of every error the engine raises on bad input."""


class InvalidTrajectoryError(EngineError):
    """The trajectory given to the engine cannot be used."""


class InvalidPrimitiveError(EngineError):
    """A primitive's parameters are missing, malformed or inconsistent."""


class LibraryMismatchError(EngineError):
    """The library does not fit the recording (different DOF, no primitives)."""
