"""The movement primitive (Sections 2, 4 and 5 of Meier, Theodorou and Schaal 2012).

A Dynamic Movement Primitive (eq. 1, :mod:`~engine.primitives.dmp`) and its stored form
(:class:`Primitive`), trained from demonstrations (Section 5, :mod:`~engine.primitives.training`)
or completed from a piece that matches nothing (Section 4,
:mod:`~engine.primitives.completion`, scored by the model evidence of Section 4.2,
:mod:`~engine.primitives.evidence`), and rolled out to the movement it generates
(:mod:`~engine.primitives.rollout`). Everything else in the engine builds on these.
"""

from engine.primitives.completion import complete_trajectory, learn_primitive, piece_evidence
from engine.primitives.evidence import log_evidence
from engine.primitives.primitive import Demonstrations, Primitive
from engine.primitives.rollout import rollout
from engine.primitives.training import train_primitive

__all__ = [
    "Demonstrations",
    "Primitive",
    "complete_trajectory",
    "learn_primitive",
    "log_evidence",
    "piece_evidence",
    "rollout",
    "train_primitive",
]
