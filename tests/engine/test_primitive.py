"""The stored form of a primitive: to_dict / from_dict and validation.

(:mod:`engine.primitives.primitive`)
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from engine.errors import InvalidPrimitiveError
from engine.primitives.primitive import Primitive

ARRAY_FIELDS = ("weights", "delta_g", "scaled", "goal", "start", "noise", "template")
SCALAR_FIELDS = (
    "name",
    "duration",
    "template_dt",
    "alpha_z",
    "beta_z",
    "alpha_x",
    "n_dof",
    "n_basis",
)


def _assert_same(a: Primitive, b: Primitive) -> None:
    for f in ARRAY_FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype, f
        np.testing.assert_array_equal(x, y, err_msg=f)
    for f in SCALAR_FIELDS:
        assert getattr(a, f) == getattr(b, f), f


@pytest.fixture(scope="module")
def primitive(drawing_library) -> Primitive:
    return next(p for p in drawing_library if p.name == "semicircle-up")


def test_round_trip_is_exact(primitive):
    """from_dict(to_dict(p)) reproduces every field bit for bit."""
    back = Primitive.from_dict(primitive.to_dict(), key="k1")
    _assert_same(primitive, back)
    assert back.key == "k1"


def test_round_trip_through_json_is_exact(primitive):
    """The document is JSON-serialisable and survives dumps/loads without loss."""
    text = json.dumps(primitive.to_dict(), allow_nan=False)
    _assert_same(primitive, Primitive.from_dict(json.loads(text)))


def test_document_holds_only_plain_types(primitive):
    """Every value of the document is a str, bool, int, float or a (nested) list of them."""

    def plain(v) -> bool:
        if isinstance(v, list):
            return all(plain(x) for x in v)
        if isinstance(v, dict):
            return all(isinstance(k, str) and plain(x) for k, x in v.items())
        return v is None or type(v) in (str, bool, int, float)

    doc = primitive.to_dict()
    assert all(plain(v) for v in doc.values()), {k: type(v) for k, v in doc.items()}
    assert doc["n_dof"] == 2 and doc["n_basis"] == primitive.weights.shape[0]


def test_provenance_is_not_a_parameter(primitive):
    """to_dict leaves origin out; an older document that carries one still loads with it."""
    doc = primitive.to_dict()
    assert "origin" not in doc
    assert Primitive.from_dict({**doc, "origin": "learned"}).origin == "learned"


def test_unscaled_flags_survive_the_round_trip(primitive):
    """The per-DOF scaled flags (here [True, False]) are kept, not reset to the default."""
    assert Primitive.from_dict(primitive.to_dict()).scaled.tolist() == [True, False]


def _doc(primitive) -> dict:
    return copy.deepcopy(primitive.to_dict())


REQUIRED = (
    "name",
    "weights",
    "delta_g",
    "duration",
    "goal",
    "start",
    "noise",
    "template",
    "template_dt",
)


@pytest.mark.parametrize("field", REQUIRED)
def test_missing_field_raises(primitive, field):
    """A document without a required field raises InvalidPrimitiveError naming the field."""
    doc = _doc(primitive)
    del doc[field]
    with pytest.raises(InvalidPrimitiveError, match=field):
        Primitive.from_dict(doc)


def _set(doc, path, value):
    doc[path] = value
    return doc


MALFORMED = {
    "delta_g of 3 DOF": lambda d: _set(d, "delta_g", [0.1, 0.2, 0.3]),
    "goal of 1 DOF": lambda d: _set(d, "goal", [0.1]),
    "scaled of 3 DOF": lambda d: _set(d, "scaled", [True, True, False]),
    "weights 1-D": lambda d: _set(d, "weights", [0.1, 0.2]),
    "weights ragged": lambda d: _set(d, "weights", [[0.1, 0.2], [0.3]]),
    "template of 3 DOF": lambda d: _set(d, "template", [[0, 0, 0], [1, 1, 1]]),
    "template of 1 sample": lambda d: _set(d, "template", [[0.0, 0.0]]),
    "NaN weight": lambda d: (d["weights"][3].__setitem__(1, math.nan), d)[1],
    "infinite goal": lambda d: _set(d, "goal", [math.inf, 0.0]),
    "NaN template": lambda d: (d["template"][2].__setitem__(0, math.nan), d)[1],
    "negative noise": lambda d: _set(d, "noise", [-1e-3, 1e-3]),
    "zero noise": lambda d: _set(d, "noise", [0.0, 1e-3]),
    "NaN noise": lambda d: _set(d, "noise", [math.nan, 1e-3]),
    "zero duration": lambda d: _set(d, "duration", 0.0),
    "NaN duration": lambda d: _set(d, "duration", math.nan),
    "text duration": lambda d: _set(d, "duration", "long"),
    "negative template_dt": lambda d: _set(d, "template_dt", -0.01),
    "unknown origin": lambda d: _set(d, "origin", "stolen"),
    "weights of strings": lambda d: _set(d, "weights", [["a", "b"]]),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_document_raises(primitive, case):
    """Wrong shapes, NaN/inf, non-positive noise or duration raise InvalidPrimitiveError."""
    doc = MALFORMED[case](_doc(primitive))
    with pytest.raises(InvalidPrimitiveError):
        Primitive.from_dict(doc)


@pytest.mark.parametrize("doc", [None, [], "primitive", 3])
def test_non_object_document_raises(doc):
    """A document that is not a JSON object raises InvalidPrimitiveError."""
    with pytest.raises(InvalidPrimitiveError):
        Primitive.from_dict(doc)


@pytest.mark.parametrize(("field", "value"), [("alpha_z", math.nan), ("alpha_x", -4.6)])
def test_non_finite_or_negative_gains_raise(primitive, field, value):
    """A document with a NaN or negative DMP gain raises InvalidPrimitiveError."""
    with pytest.raises(InvalidPrimitiveError):
        Primitive.from_dict(_set(_doc(primitive), field, value))


def test_invalid_primitive_error_is_a_value_error():
    """Callers that catch ValueError also catch the engine's errors."""
    assert issubclass(InvalidPrimitiveError, ValueError)


def test_with_returns_a_validated_copy(primitive):
    """with_ replaces fields and validates the copy; the original is unchanged."""
    renamed = primitive.with_(name="arc", key="7")
    assert (renamed.name, renamed.key) == ("arc", "7")
    assert primitive.name == "semicircle-up"
    with pytest.raises(InvalidPrimitiveError):
        primitive.with_(noise=np.array([1.0, -1.0]))
