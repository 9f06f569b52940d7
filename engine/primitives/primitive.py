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

#: Version of the dictionary layout written by :meth:`Primitive.to_dict` (2 adds
#: ``demonstrations``; documents of version 1 still load, without it).
PARAMETERS_VERSION = 2
#: A demonstration whose first (last) sample moves at this share of its peak speed or
#: more starts (ends) under way (:attr:`Demonstrations.start_speeds`).
UNDER_WAY = 0.2


@dataclass(frozen=True, eq=False)
class Demonstrations:
    """What a primitive's training demonstrations showed of its variability.

    The matcher turns it into priors over the duration and the goal offsets of a match
    (:mod:`engine.matching.priors`); a primitive without it (a document exported before
    it existed) gets the priors' widest default around its nominal values.

    Attributes
    ----------
    durations : ndarray, shape (n_demos,)
        Duration of each demonstration (each unit, for a repeated movement) in seconds.
    offsets : ndarray, shape (n_demos, n_dof)
        ``g - p0`` of each, in the recording's length unit, sign included.
    extents : ndarray, shape (n_demos,)
        Largest range over DOF of each, in the length unit.
    residual : ndarray, shape (n_dof,)
        Training residual: RMS difference between each demonstration and the
        primitive's rollout at its duration, start and goal, relative to its extent
        (dimensionless; the square root of the learned noise before its floor).
    repetitions : ndarray of int, shape (n_sources,)
        Units cut from each original demonstration (all 1: the movement is not
        repeated; more: the primitive is the unit of a repeated movement).
    held_out : ndarray, shape (n_dof,), or None
        The residual measured on demonstrations left out of the fit (near-copies left
        out together; see :mod:`engine.primitives.calibration`), like ``residual``;
        ``None`` when they could not be split.
    start_speeds : ndarray, shape (n_sources,), or None
        Speed at the first sample of each original demonstration over its largest speed
        (dimensionless, 0 for one that starts at rest): where the person who cut the
        demonstrations puts the start of this movement. ``None`` when unknown (a learned
        primitive, a document exported before it was kept); reported cuts then stay
        where the recording's speed puts them (see
        :func:`engine.segmentation.cut_prior.follow_starts`).
    end_speeds : ndarray, shape (n_sources,), or None
        The same at the last sample of each original demonstration (0 for one that ends
        at rest). ``None`` when unknown. Where every demonstration starts (ends) at
        :data:`UNDER_WAY` or more, the movement is only seen under way there
        (:attr:`starts_under_way`, :attr:`ends_under_way`), and a piece that starts
        (ends) at rest is not fitted to it where it is rhythmic
        (:mod:`engine.matching.under_way`).
    inner_stops : ndarray of int, shape (n_sources,), or None
        Full stops inside each original demonstration, away from its ends
        (:func:`engine.kinematics.inner_stops`): whether this movement pauses on its way.
        ``None`` when unknown (a learned primitive, a document exported before it was
        kept).
    """

    durations: FloatArray
    offsets: FloatArray
    extents: FloatArray
    residual: FloatArray
    repetitions: NDArray[np.int64]
    held_out: FloatArray | None = None
    start_speeds: FloatArray | None = None
    inner_stops: NDArray[np.int64] | None = None
    end_speeds: FloatArray | None = None

    def __post_init__(self) -> None:
        d = np.asarray(self.durations, dtype=float).reshape(-1)
        o = np.asarray(self.offsets, dtype=float)
        e = np.asarray(self.extents, dtype=float).reshape(-1)
        r = np.asarray(self.residual, dtype=float).reshape(-1)
        n = np.asarray(self.repetitions, dtype=np.int64).reshape(-1)
        if d.shape[0] < 1 or o.ndim != 2 or o.shape[0] != d.shape[0] or e.shape != d.shape:
            raise InvalidPrimitiveError(
                "demonstrations need durations (n,), offsets (n, n_dof) and extents (n,), "
                f"got {d.shape}, {o.shape}, {e.shape}"
            )
        if r.shape != (o.shape[1],):
            raise InvalidPrimitiveError(
                f"demonstrations.residual must have shape ({o.shape[1]},), got {r.shape}"
            )
        if not all(np.all(np.isfinite(a)) for a in (d, o, e, r)):
            raise InvalidPrimitiveError("demonstrations must be finite")
        if np.any(d <= 0) or np.any(e < 0) or np.any(r < 0):
            raise InvalidPrimitiveError(
                "demonstration durations must be positive, extents and residuals >= 0"
            )
        if n.shape[0] < 1 or np.any(n < 0):
            raise InvalidPrimitiveError("demonstrations.repetitions must be counts")
        if self.held_out is not None:
            h = np.asarray(self.held_out, dtype=float).reshape(-1)
            if h.shape != r.shape or not np.all(np.isfinite(h)) or np.any(h < 0):
                raise InvalidPrimitiveError(
                    f"demonstrations.held_out must be {r.shape[0]} finite values >= 0"
                )
            object.__setattr__(self, "held_out", h)
        for attr in ("start_speeds", "end_speeds"):
            if getattr(self, attr) is not None:
                object.__setattr__(self, attr, _speeds(getattr(self, attr), attr))
        if self.inner_stops is not None:
            object.__setattr__(self, "inner_stops", _counts(self.inner_stops))
        for name, arr in (
            ("durations", d),
            ("offsets", o),
            ("extents", e),
            ("residual", r),
            ("repetitions", n),
        ):
            object.__setattr__(self, name, arr)

    @property
    def calibration(self) -> float:
        """How much larger the held-out residual is than the in-sample one (>= 1).

        The mean over DOF of the ratio of the variances; 1 without ``held_out``.
        """
        if self.held_out is None:
            return 1.0
        ratio = self.held_out**2 / np.maximum(self.residual**2, 1e-300)
        return float(max(1.0, np.mean(ratio)))

    @property
    def start_speed(self) -> float | None:
        """The median of ``start_speeds``; ``None`` without them."""
        if self.start_speeds is None:
            return None
        return float(np.median(self.start_speeds))

    @property
    def end_speed(self) -> float | None:
        """The median of ``end_speeds``; ``None`` without them."""
        if self.end_speeds is None:
            return None
        return float(np.median(self.end_speeds))

    @property
    def starts_under_way(self) -> bool:
        """Whether every demonstration starts at :data:`UNDER_WAY` or more (``False``
        without ``start_speeds``)."""
        return self.start_speeds is not None and bool(np.min(self.start_speeds) >= UNDER_WAY)

    @property
    def ends_under_way(self) -> bool:
        """Whether every demonstration ends at :data:`UNDER_WAY` or more (``False``
        without ``end_speeds``)."""
        return self.end_speeds is not None and bool(np.min(self.end_speeds) >= UNDER_WAY)

    @property
    def pauses_inside(self) -> bool | None:
        """Whether most demonstrations stop on their way; ``None`` without ``inner_stops``."""
        if self.inner_stops is None:
            return None
        return bool(np.mean(self.inner_stops > 0) > 0.5)

    @property
    def repeated(self) -> bool:
        """Whether the primitive is the unit of a repeated movement."""
        return bool(np.any(self.repetitions > 1))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "durations": self.durations.tolist(),
            "offsets": self.offsets.tolist(),
            "extents": self.extents.tolist(),
            "residual": self.residual.tolist(),
            "repetitions": self.repetitions.tolist(),
            "held_out": None if self.held_out is None else self.held_out.tolist(),
            "start_speeds": None if self.start_speeds is None else self.start_speeds.tolist(),
            "inner_stops": None if self.inner_stops is None else self.inner_stops.tolist(),
            "end_speeds": None if self.end_speeds is None else self.end_speeds.tolist(),
        }

    @classmethod
    def from_dict(cls, doc: Any) -> Demonstrations:
        """Rebuild from :meth:`to_dict` output; raises :class:`InvalidPrimitiveError`."""
        if not isinstance(doc, dict):
            raise InvalidPrimitiveError("demonstrations must be an object")
        missing = [k for k in ("durations", "offsets", "extents", "residual") if k not in doc]
        if missing:
            raise InvalidPrimitiveError(f"demonstrations lacks {', '.join(missing)}")
        durations = np.asarray(doc["durations"], dtype=float)
        return cls(
            durations=durations,
            offsets=np.asarray(doc["offsets"], dtype=float),
            extents=np.asarray(doc["extents"], dtype=float),
            residual=np.asarray(doc["residual"], dtype=float),
            repetitions=np.asarray(doc.get("repetitions", [1] * durations.size), dtype=np.int64),
            held_out=(
                None if doc.get("held_out") is None else np.asarray(doc["held_out"], dtype=float)
            ),
            start_speeds=doc.get("start_speeds"),  # checked and converted on creation
            inner_stops=doc.get("inner_stops"),
            end_speeds=doc.get("end_speeds"),
        )


def _speeds(value: Any, field: str) -> FloatArray:
    """``value`` as speed shares, shape (n,); raises :class:`InvalidPrimitiveError`."""
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape[0] < 1 or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise InvalidPrimitiveError(
            f"demonstrations.{field} must be one or more finite values >= 0"
        )
    return v


def _counts(value: Any) -> NDArray[np.int64]:
    """``value`` (a list or an array) as counts, shape (n,); raises
    :class:`InvalidPrimitiveError`."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidPrimitiveError("demonstrations.inner_stops must be counts >= 0") from exc
    if arr.size < 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr % 1):
        raise InvalidPrimitiveError("demonstrations.inner_stops must be counts >= 0")
    return arr.astype(np.int64)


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
    demonstrations : Demonstrations or None
        The spread of the training demonstrations (durations, goal offsets), which sets
        the priors of a match; ``None`` for documents written before it was kept.
    kind : {"discrete", "rhythmic"}
        A point-to-point DMP (eq. 1), or a rhythmic one (:mod:`engine.primitives.rhythmic`):
        then ``weights`` is its limit cycle's shape on the von Mises basis, ``duration``
        its period, ``goal`` the centre of its oscillation, and ``delta_g`` is 0.
    dof_groups : tuple of tuple of int, or None
        Groups of DOF that each keep their own phase in a match (two arms moving at
        once, each with its own timing): every DOF in exactly one group, at least two
        groups; a discrete primitive only. ``None``: one phase for all DOF.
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
    demonstrations: Demonstrations | None = None
    kind: str = "discrete"
    dof_groups: tuple[tuple[int, ...], ...] | None = None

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
        if self.demonstrations is not None and self.demonstrations.offsets.shape[1] != n_dof:
            raise InvalidPrimitiveError(
                f"demonstrations have {self.demonstrations.offsets.shape[1]} DOF, "
                f"the primitive {n_dof}"
            )
        if self.kind not in ("discrete", "rhythmic"):
            raise InvalidPrimitiveError(f"kind must be 'discrete' or 'rhythmic', got {self.kind!r}")
        if self.dof_groups is not None:
            groups = tuple(tuple(int(d) for d in g) for g in self.dof_groups)
            flat = sorted(d for g in groups for d in g)
            if len(groups) < 2 or any(not g for g in groups) or flat != list(range(n_dof)):
                raise InvalidPrimitiveError(
                    f"dof_groups must split the {n_dof} DOF into two or more groups, each "
                    f"DOF in one, got {self.dof_groups}"
                )
            if self.kind != "discrete":
                raise InvalidPrimitiveError("dof_groups apply to discrete primitives only")
            object.__setattr__(self, "dof_groups", groups)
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
    def rhythmic(self) -> bool:
        """Whether the primitive is rhythmic (a limit cycle) rather than discrete."""
        return self.kind == "rhythmic"

    @property
    def phase_group(self) -> NDArray[np.int64]:
        """Phase group of each DOF (all 0 without :attr:`dof_groups`), shape (n_dof,)."""
        group = np.zeros(self.n_dof, dtype=np.int64)
        for i, g in enumerate(self.dof_groups or ()):
            group[list(g)] = i
        return group

    @property
    def tau(self) -> float:
        """Nominal time scale ``tau = 1 / duration`` of eq. 1, in 1/s."""
        return 1.0 / self.duration

    def with_(self, **changes: Any) -> Primitive:
        """Return a copy with some fields replaced (``key``, ``name``, ``origin``...)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready parameter document (lists of floats, no pickle)."""
        doc = {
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
            "kind": self.kind,
        }
        if self.demonstrations is not None:
            doc["demonstrations"] = self.demonstrations.to_dict()
        if self.dof_groups is not None:
            doc["dof_groups"] = [list(g) for g in self.dof_groups]
        return doc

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
                kind=str(doc.get("kind", "discrete")),
                dof_groups=doc.get("dof_groups"),  # checked and converted on creation
                demonstrations=(
                    Demonstrations.from_dict(doc["demonstrations"])
                    if doc.get("demonstrations") is not None
                    else None
                ),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, InvalidPrimitiveError):
                raise
            raise InvalidPrimitiveError(f"malformed primitive document: {exc}") from exc
