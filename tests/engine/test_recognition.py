"""engine.recognise: whether a whole movement is already a primitive of a library."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from fixtures import drawing


@pytest.fixture(scope="module")
def library():
    demos, dt = drawing.library_demonstrations(0)
    return [engine.train_primitive(v, dt, name=k) for k, v in demos.items()], dt


def test_held_out_instances_are_recognised_as_their_primitive(library):
    """Every held-out instance of a primitive is recognised as that primitive."""
    lib, dt = library
    names = [p.name for p in lib]
    for name, instances in drawing.test_instances(1).items():
        for y in instances:
            found = engine.recognise(y, dt, lib)
            assert found is not None and names[found.index] == name


def test_a_movement_unlike_every_candidate_is_not_recognised(library):
    """A semicircle is not recognised by a library of lines and squiggles."""
    lib, dt = library
    others = [p for p in lib if not p.name.startswith("semicircle")]
    y = drawing.test_instances(1)["semicircle-up"][0]
    assert engine.recognise(y, dt, others) is None


def test_an_empty_library_recognises_nothing(library):
    """No candidates, no recognition."""
    _, dt = library
    assert engine.recognise(np.linspace(0, 1, 50)[:, None] * [1.0, 0.5], dt, []) is None


def test_a_strict_threshold_refuses_what_the_default_accepts(library):
    """The threshold is the novelty test: a stricter one refuses the same match."""
    lib, dt = library
    y = drawing.test_instances(1)["line"][0]
    found = engine.recognise(y, dt, lib)
    assert found is not None
    assert engine.recognise(y, dt, lib, threshold=-0.5 * found.misfit + 1e-6) is None


def test_wrong_dof_is_refused(library):
    """A 3-DOF movement against a 2-DOF library raises LibraryMismatchError."""
    lib, dt = library
    with pytest.raises(engine.LibraryMismatchError):
        engine.recognise(np.zeros((50, 3)), dt, lib)
