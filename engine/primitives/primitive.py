"""The stored form of a movement primitive: everything the engine needs to use it.

A :class:`Primitive` is a frozen record of a trained DMP (eq. 1 of Meier et al. 2012)
plus what the matcher and the DTW baseline need. It converts to and from a plain,
JSON-ready dictionary so that a library can be stored, exported and imported unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidPrimitiveError

FloatArray = NDArray[np.float64]

#: Version of the dictionary layout written by :meth:`Primitive.to_dict`.
PARAMETERS_VERSION = 1


@dataclass(frozen=True, eq=False)
class Primitive:
    """A trained Dynamic Movement Primitive with one shared phase for all DOF.

    Attributes
    ----------
    name : str
        Human-readable label.
    weights : ndarray, shape (n_basis, n_dof)
        Forcing-term weights ``w`` per degree of freedom.
    delta_g : ndarray, shape (n_dof,)
        ``g_fit - p0_fit`` of the (averaged) demonstrations, in the recording's length unit.
    scaled : ndarray of bool, shape (n_dof,)
        Whether the DOF uses the spatial scaling ``s = (g - p0) / delta_g``. DOF whose
        demonstrations start and end at the same place (``|delta_g|`` small against the
        movement's extent) use ``s = 1``: their shape is kept and only translated.
    duration : float
        Nominal movement duration ``1 / tau`` in seconds (mean of the demonstrations).
    goal : ndarray, shape (n_dof,)
        Nominal goal (mean end point of the demonstrations).
    start : ndarray, shape (n_dof,)
        Nominal start (mean first point of the demonstrations).
    noise : ndarray, shape (n_dof,)
        Observation-noise variance ``R`` per DOF relative to the squared extent of the
        movement (dimensionless), learned by EM with tau and g fixed.
    template : ndarray, shape (n_template, n_dof)
        One stored demonstration, the DTW baseline's template.
    template_dt : float
        Sample period of ``template`` in seconds.
    key : str
        Identifier used to refer to the primitive in results (the service's id).
    alpha_z, beta_z, alpha_x : float
        Gains of the transformation and canonical systems.
    origin : str
        ``"demonstrations"``, ``"learned"`` or ``"imported"``.
    """

    name: str
    weights: FloatArray
    delta_g: FloatArray
    scaled: NDArray[np.bool_]
    duration: float
    goal: FloatArray
    start: FloatArray
    noise: FloatArray
    template: FloatArray
    template_dt: float
    key: str = ""
    alpha_z: float = 25.0
    beta_z: float = 6.25
    alpha_x: float = 4.605170185988091  # -ln(0.01): the phase is 0.01 at t = duration
    origin: str = "demonstrations"
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=float)
        if w.ndim != 2 or w.shape[0] < 1 or w.shape[1] < 1:
            raise InvalidPrimitiveError(
                f"weights must have shape (n_basis, n_dof), got {np.shape(self.weights)}"
            )
        n_dof = w.shape[1]
        object.__setattr__(self, "weights", w)
        for name in ("delta_g", "goal", "start", "noise"):
            arr = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if arr.shape != (n_dof,):
                raise InvalidPrimitiveError(
                    f"{name} must have shape ({n_dof},) to match weights, got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise InvalidPrimitiveError(f"{name} must be finite, got {arr.tolist()}")
            object.__setattr__(self, name, arr)
        scaled = np.asarray(self.scaled, dtype=bool).reshape(-1)
        if scaled.shape != (n_dof,):
            raise InvalidPrimitiveError(f"scaled must have shape ({n_dof},), got {scaled.shape}")
        object.__setattr__(self, "scaled", scaled)
        tpl = np.asarray(self.template, dtype=float)
        if tpl.ndim != 2 or tpl.shape[1] != n_dof or tpl.shape[0] < 2:
            raise InvalidPrimitiveError(
                f"template must have shape (n >= 2, {n_dof}), got {np.shape(self.template)}"
            )
        object.__setattr__(self, "template", tpl)
        if not np.all(np.isfinite(w)) or not np.all(np.isfinite(tpl)):
            raise InvalidPrimitiveError("weights and template must be finite")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise InvalidPrimitiveError(
                f"duration must be a positive number of seconds, got {self.duration}"
            )
        if not (np.isfinite(self.template_dt) and self.template_dt > 0):
            raise InvalidPrimitiveError(f"template_dt must be positive, got {self.template_dt}")
        if np.any(self.noise <= 0):
            raise InvalidPrimitiveError(f"noise must be positive, got {self.noise.tolist()}")
        for gain in ("alpha_z", "beta_z", "alpha_x"):
            value = getattr(self, gain)
            if not (np.isfinite(value) and value > 0):
                raise InvalidPrimitiveError(f"{gain} must be a positive number, got {value}")
        if self.origin not in ("demonstrations", "learned", "imported"):
            raise InvalidPrimitiveError(
                f"origin must be 'demonstrations', 'learned' or 'imported', got {self.origin!r}"
            )

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom."""
        return int(self.weights.shape[1])

    @property
    def n_basis(self) -> int:
        """Number of Gaussian basis functions per DOF."""
        return int(self.weights.shape[0])

    @property
    def tau(self) -> float:
        """Nominal time scale ``tau = 1 / duration`` of eq. 1, in 1/s."""
        return 1.0 / self.duration

    def with_(self, **changes: Any) -> Primitive:
        """Return a copy with some fields replaced (``key``, ``name``, ``origin``...)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready parameter document (lists of floats, no pickle)."""
        return {
            "version": PARAMETERS_VERSION,
            "name": self.name,
            "n_dof": self.n_dof,
            "n_basis": self.n_basis,
            "weights": self.weights.tolist(),
            "delta_g": self.delta_g.tolist(),
            "scaled": self.scaled.tolist(),
            "duration": float(self.duration),
            "goal": self.goal.tolist(),
            "start": self.start.tolist(),
            "noise": self.noise.tolist(),
            "template": self.template.tolist(),
            "template_dt": float(self.template_dt),
            "alpha_z": float(self.alpha_z),
            "beta_z": float(self.beta_z),
            "alpha_x": float(self.alpha_x),
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any], *, key: str = "") -> Primitive:
        """Rebuild a primitive from :meth:`to_dict` output.

        Raises
        ------
        InvalidPrimitiveError
            If a field is missing or has the wrong shape or type.
        """
        if not isinstance(doc, dict):
            raise InvalidPrimitiveError(
                f"a primitive document must be an object, got {type(doc).__name__}"
            )
        required = (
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
        missing = [k for k in required if k not in doc]
        if missing:
            raise InvalidPrimitiveError(f"primitive document lacks {', '.join(missing)}")
        try:
            weights = np.asarray(doc["weights"], dtype=float)
            n_dof = weights.shape[1] if weights.ndim == 2 else 0
            return cls(
                name=str(doc["name"]),
                weights=weights,
                delta_g=np.asarray(doc["delta_g"], dtype=float),
                scaled=np.asarray(doc.get("scaled", [True] * n_dof), dtype=bool),
                duration=float(doc["duration"]),
                goal=np.asarray(doc["goal"], dtype=float),
                start=np.asarray(doc["start"], dtype=float),
                noise=np.asarray(doc["noise"], dtype=float),
                template=np.asarray(doc["template"], dtype=float),
                template_dt=float(doc["template_dt"]),
                key=key or str(doc.get("key", "")),
                alpha_z=float(doc.get("alpha_z", 25.0)),
                beta_z=float(doc.get("beta_z", 6.25)),
                alpha_x=float(doc.get("alpha_x", 4.605170185988091)),
                origin=str(doc.get("origin", "imported")),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, InvalidPrimitiveError):
                raise
            raise InvalidPrimitiveError(f"malformed primitive document: {exc}") from exc
