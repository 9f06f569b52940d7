"""Scoring pieces against a rhythmic primitive (:mod:`engine.primitives.rhythmic`).

A rhythmic primitive's movement is a limit cycle ``c + S(phi)``; a piece of a recording
is explained by it at a frequency ``Omega`` and a starting phase ``phi0`` (a *row*) as::

    y_k = c + a S(phi0 + Omega k dt)          per DOF, k = 0 .. h - 1

with a free centre ``c`` and a free amplitude ``a`` per DOF, by least squares with the
same model as the discrete scoring (:mod:`engine.matching.scoring`): the residual
variance is the primitive's learned noise relative to the piece's extent, the first
sample carries the start-state prior (:data:`~engine.matching.scoring.START_WEIGHT`
observations of ``c + a S(phi0) = y_0``); the amplitude pays, like a discrete
primitive's goal offsets, ``OFFSET_WEIGHT`` score-seconds times the mean over DOF of
``z**2 / 2`` of a Gaussian prior around 1 of spread :data:`AMPLITUDE_SPREAD` (a mirrored
cycle, ``a < 0``, or none at all, ``a = 0``, is unlikely). A piece may
have any length from :data:`MIN_CYCLES` cycles to the window. Rows are a geometric grid
of periods around the demonstrated ones times :data:`PHASES` starting phases; the
duration prior (:mod:`engine.matching.priors`) applies to the period. Every piece end
of a start is scored in one pass of running sums, compiled with numba.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from engine.matching import priors
from engine.primitives.primitive import Primitive
from engine.primitives.rhythmic import shape

FloatArray = NDArray[np.float64]

#: Starting phases per cycle in the grid of rows.
PHASES = 8
#: Points per cycle on which the shape's harmonics are computed.
TABLE = 1024
#: Fourier harmonics of the shape kept for scoring.
HARMONICS = 6
#: Ratio between neighbouring periods of the grid.
PERIOD_STEP = 1.04
#: Shortest piece, in cycles.
MIN_CYCLES = 0.8
#: Spread of the amplitude prior (relative to the primitive's shape).
AMPLITUDE_SPREAD = 0.4


@dataclass(frozen=True)
class RhythmicBank:
    """A rhythmic primitive's shape on a grid of rows (period, starting phase).

    The shape is kept as its first :data:`HARMONICS` Fourier harmonics, ``S(phi) = sum_m
    2 Re(A_m exp(i m phi))``: the sum of the shape against the data over any piece is
    then a few differences of prefix sums of ``exp(i m Omega t) y(t)`` over the whole
    recording (one per period and harmonic), so a piece costs the same whatever its
    length.

    Attributes
    ----------
    periods : ndarray, shape (n_periods,)
        Periods of the grid in seconds; row ``r`` is period ``r // PHASES`` at starting
        phase ``(r % PHASES) / PHASES`` cycles.
    harmonics : ndarray of complex, shape (HARMONICS, n_dof)
        ``A_m`` for ``m = 1 .. HARMONICS``.
    cum_s, cum_s2 : ndarray, shape (n_rows, n_steps, n_dof)
        Prefix sums of the shape along each row and of its square.
    s0 : ndarray, shape (n_rows, n_dof)
        The shape at each row's first sample.
    lo : ndarray of int, shape (n_rows,)
        Shortest admissible ``h - 1`` per row.
    dt : float
    """

    periods: FloatArray
    harmonics: NDArray[np.complex128]
    cum_s: FloatArray
    cum_s2: FloatArray
    s0: FloatArray
    lo: NDArray[np.int64]
    dt: float

    @property
    def n_steps(self) -> int:
        return int(self.cum_s.shape[1])

    @property
    def row_periods(self) -> FloatArray:
        return np.repeat(self.periods, PHASES)

    @property
    def row_phases(self) -> FloatArray:
        return np.tile(np.arange(PHASES) / PHASES, self.periods.shape[0])


def period_grid(shortest: float, longest: float) -> FloatArray:
    """Geometric grid of periods (s) from ``shortest`` to ``longest``."""
    n = int(np.ceil(np.log(longest / shortest) / np.log(PERIOD_STEP))) + 1
    return shortest * PERIOD_STEP ** np.arange(max(n, 1))


def harmonics_of(primitive: Primitive) -> NDArray[np.complex128]:
    """The first :data:`HARMONICS` Fourier coefficients of the shape, (HARMONICS, n_dof)."""
    grid = 2.0 * np.pi * np.arange(TABLE) / TABLE
    spectrum = np.fft.fft(shape(primitive.weights, grid), axis=0) / TABLE
    return np.ascontiguousarray(spectrum[1 : HARMONICS + 1])


def rhythmic_bank(
    primitive: Primitive, periods: FloatArray, n_steps: int, dt: float
) -> RhythmicBank:
    """The rows of ``primitive`` for every period of ``periods`` and :data:`PHASES` phases."""
    periods = np.asarray(periods, dtype=float)
    coef = harmonics_of(primitive)
    per = np.repeat(periods, PHASES)
    ph0 = np.tile(np.arange(PHASES) / PHASES, periods.shape[0])
    k = np.arange(n_steps)
    phi = 2.0 * np.pi * (ph0[:, None] + k[None, :] * dt / per[:, None])  # (n_rows, n_steps)
    m = np.arange(1, HARMONICS + 1)
    s = np.zeros((per.shape[0], n_steps, primitive.n_dof))
    for j, mm in enumerate(m):
        s += 2.0 * np.real(np.exp(1j * mm * phi)[..., None] * coef[j][None, None, :])
    return RhythmicBank(
        periods=periods,
        harmonics=coef,
        cum_s=np.cumsum(s, axis=1),
        cum_s2=np.cumsum(s * s, axis=1),
        s0=np.ascontiguousarray(s[:, 0, :]),
        lo=np.ceil(MIN_CYCLES * per / dt).astype(np.int64),
        dt=dt,
    )


def recording_sums(y: FloatArray, periods: FloatArray, dt: float) -> NDArray[np.complex128]:
    """Prefix sums of ``exp(i m Omega t) y(t)`` over a recording.

    Returns
    -------
    ndarray of complex, shape (n_periods, HARMONICS, n + 1, n_dof)
        Entry ``[o, m - 1, t]`` sums samples ``0 .. t - 1`` at period ``periods[o]``.
    """
    n = y.shape[0]
    t = np.arange(n)
    out = np.zeros((periods.shape[0], HARMONICS, n + 1, y.shape[1]), dtype=np.complex128)
    for o, period in enumerate(periods):
        omega = 2.0 * np.pi * dt / period
        for j in range(HARMONICS):
            rot = np.exp(1j * (j + 1) * omega * t)
            out[o, j, 1:] = np.cumsum(rot[:, None] * y, axis=0)
    return out


@njit(cache=True, nogil=True)
def _score_rhythmic(
    y: FloatArray,
    cum_y: FloatArray,
    cum_y2: FloatArray,
    sums: NDArray[np.complex128],
    coef: NDArray[np.complex128],
    periods: FloatArray,
    n_phases: int,
    cum_s: FloatArray,
    cum_s2: FloatArray,
    s0: FloatArray,
    lo: NDArray[np.int64],
    starts: NDArray[np.int64],
    lengths: NDArray[np.int64],
    n_ends: NDArray[np.int64],
    noise: FloatArray,
    row_cost: FloatArray,
    scale: float,
    ext_floor: float,
    dt: float,
    start_weight: float,
    amp_spread: float,
    amp_weight: float,
    out_score: FloatArray,
    out_row: NDArray[np.int64],
    out_theta: FloatArray,
    out_misfit: FloatArray,
    out_prior: FloatArray,
) -> None:
    """Best row per piece end for several starts (see :func:`fit_rhythmic_starts`).

    ``lengths[s, :n_ends[s]]`` ascending; outputs (n_starts, max_ends[, n_dof, 3]).
    """
    n_dof = y.shape[1]
    n_harm = coef.shape[0]
    n_per = periods.shape[0]
    n_steps = cum_s.shape[1]
    hi = np.empty(n_dof)
    low = np.empty(n_dof)
    syr = np.empty(n_dof)
    rot_re = np.empty((n_phases, n_harm))
    rot_im = np.empty((n_phases, n_harm))
    for p in range(n_phases):
        for m in range(n_harm):
            ang = 2.0 * np.pi * (m + 1) * p / n_phases
            rot_re[p, m] = np.cos(ang)
            rot_im[p, m] = np.sin(ang)
    th = np.zeros((n_dof, 3))
    back = np.empty((n_per, n_harm), dtype=np.complex128)
    dre = np.empty((n_harm, n_dof))
    dim = np.empty((n_harm, n_dof))
    for s in range(starts.shape[0]):
        a = starts[s]
        for e in range(n_ends[s]):
            out_score[s, e] = -np.inf
            out_misfit[s, e] = np.inf
            out_row[s, e] = 0
            out_prior[s, e] = 0.0
        for o in range(n_per):
            omega = 2.0 * np.pi * dt / periods[o]
            for m in range(n_harm):
                ang = -(m + 1) * omega * a
                back[o, m] = np.cos(ang) + 1j * np.sin(ang)
        for d in range(n_dof):
            hi[d] = y[a, d]
            low[d] = y[a, d]
        k = 0
        for e in range(n_ends[s]):
            h = lengths[s, e]
            if h > n_steps:
                break
            while k < h:  # running extent of the piece
                for d in range(n_dof):
                    v = y[a + k, d]
                    if v > hi[d]:
                        hi[d] = v
                    if v < low[d]:
                        low[d] = v
                k += 1
            ext = 0.0
            for d in range(n_dof):
                if hi[d] - low[d] > ext:
                    ext = hi[d] - low[d]
            if ext < ext_floor:
                ext = ext_floor
            for o in range(n_per):
                if lo[o * n_phases] > h - 1:
                    continue
                for m in range(n_harm):
                    for d in range(n_dof):
                        z = (sums[o, m, a + h, d] - sums[o, m, a, d]) * back[o, m] * coef[m, d]
                        dre[m, d] = 2.0 * z.real
                        dim[m, d] = 2.0 * z.imag
                for p in range(n_phases):
                    r = o * n_phases + p
                    rc = row_cost[r]
                    if rc == np.inf or h - 1 < lo[r]:
                        continue
                    total = 0.0
                    chi = 0.0
                    za = 0.0
                    for d in range(n_dof):
                        acc = 0.0
                        for m in range(n_harm):
                            acc += dre[m, d] * rot_re[p, m] - dim[m, d] * rot_im[p, m]
                        y0 = y[a, d]
                        sum_y = cum_y[a + h, d] - cum_y[a, d]
                        # the piece relative to its first sample
                        b0 = sum_y - h * y0
                        syr[d] = acc - y0 * cum_s[r, h - 1, d]
                        yy = cum_y2[a + h, d] - cum_y2[a, d] - 2.0 * y0 * sum_y + h * y0 * y0
                        var = noise[d] * ext * ext
                        sd0 = s0[r, d]
                        a00 = h + start_weight
                        a01 = cum_s[r, h - 1, d] + start_weight * sd0
                        a11 = cum_s2[r, h - 1, d] + start_weight * sd0 * sd0
                        det = a00 * a11 - a01 * a01
                        b1 = syr[d]
                        if det <= 1e-12 * a00 * a11:
                            c = b0 / a00
                            amp = 0.0
                        else:
                            c = (a11 * b0 - a01 * b1) / det
                            amp = (a00 * b1 - a01 * b0) / det
                        sse = yy - (c * b0 + amp * b1)
                        if sse < 0.0:
                            sse = 0.0
                        chi += sse / (h * var)
                        total += np.log(2.0 * np.pi * var / (scale * scale))
                        z = (amp - 1.0) / amp_spread
                        za += z * z
                        th[d, 0] = c + y0
                        th[d, 1] = c + amp * sd0 + y0
                        th[d, 2] = amp
                    pen = (rc + 0.5 * amp_weight * za / n_dof) / ((h - 1) * dt)
                    score = -0.5 * (total + chi) / n_dof - pen
                    if score > out_score[s, e]:
                        out_score[s, e] = score
                        out_row[s, e] = r
                        out_misfit[s, e] = chi / n_dof
                        out_prior[s, e] = pen
                        for d in range(n_dof):
                            for i in range(3):
                                out_theta[s, e, d, i] = th[d, i]


@dataclass(frozen=True)
class RhythmicFits:
    """Best fits of a rhythmic primitive to pieces from one start, shape (1, n_ends, ...).

    ``theta[..., d, :]`` is ``(c, c + a S(phi0), a)``: the centre, the fitted start and the
    amplitude of DOF ``d``.
    """

    score: FloatArray
    row: NDArray[np.int64]
    theta: FloatArray
    misfit: FloatArray
    prior: FloatArray


def fit_rhythmic_starts(
    bank: RhythmicBank,
    y: FloatArray,
    sums: NDArray[np.complex128],
    starts: list[int],
    lengths: list[NDArray[np.int64]],
    scale: float,
    *,
    noise: FloatArray,
    row_cost: FloatArray,
    start_weight: float,
) -> list[RhythmicFits]:
    """Fit the rhythmic primitive of ``bank`` to ``y[a : a + h]`` for many starts ``a``.

    ``sums`` is :func:`recording_sums` of ``y`` on the bank's periods. Lengths beyond
    the bank's ``n_steps`` get score ``-inf``.
    """
    from engine.matching.scoring import EXTENT_FLOOR  # noqa: PLC0415 (same layer)

    n_dof = y.shape[1]
    n_s = len(starts)
    orders = [np.argsort(np.asarray(lens), kind="stable") for lens in lengths]
    width = max([len(lens) for lens in lengths] + [1])
    lens_arr = np.zeros((n_s, width), dtype=np.int64)
    n_ends = np.zeros(n_s, dtype=np.int64)
    for i, (lens, order) in enumerate(zip(lengths, orders, strict=True)):
        sl = np.asarray(lens, dtype=np.int64)[order]
        lens_arr[i, : sl.shape[0]] = sl
        n_ends[i] = sl.shape[0]
    score = np.full((n_s, width), -np.inf)
    row = np.zeros((n_s, width), dtype=np.int64)
    theta = np.zeros((n_s, width, n_dof, 3))
    misfit = np.full((n_s, width), np.inf)
    prior = np.zeros((n_s, width))
    cum_y = np.zeros((y.shape[0] + 1, n_dof))
    cum_y[1:] = np.cumsum(y, axis=0)
    cum_y2 = np.zeros((y.shape[0] + 1, n_dof))
    cum_y2[1:] = np.cumsum(y * y, axis=0)
    _score_rhythmic(
        np.ascontiguousarray(y, dtype=float),
        cum_y,
        cum_y2,
        sums,
        bank.harmonics,
        bank.periods,
        PHASES,
        bank.cum_s,
        bank.cum_s2,
        bank.s0,
        bank.lo,
        np.asarray(starts, dtype=np.int64),
        lens_arr,
        n_ends,
        np.asarray(noise, dtype=float),
        np.asarray(row_cost, dtype=float),
        float(scale),
        float(EXTENT_FLOOR * scale),
        float(bank.dt),
        float(start_weight),
        float(AMPLITUDE_SPREAD),
        float(priors.OFFSET_WEIGHT),
        score,
        row,
        theta,
        misfit,
        prior,
    )
    out = []
    for i, order in enumerate(orders):
        n = order.shape[0]
        inv = np.empty(n, dtype=np.int64)
        inv[order] = np.arange(n)
        out.append(
            RhythmicFits(
                score[i, inv][None],
                row[i, inv][None],
                theta[i, inv][None],
                misfit[i, inv][None],
                prior[i, inv][None],
            )
        )
    return out


class RhythmicStack:
    """One rhythmic primitive ready for the matcher: its rows, noise and row costs.

    Plays the part a :class:`~engine.matching.bank_stack.BankStack` plays for discrete
    primitives (the matcher keeps each rhythmic primitive in a stack of its own).
    """

    def __init__(
        self,
        primitive: Primitive,
        periods: FloatArray,
        n_steps: int,
        dt: float,
        *,
        row_cost: FloatArray,
        start_weight: float,
    ) -> None:
        self.bank = rhythmic_bank(primitive, periods, n_steps, dt)
        #: ``1 / period`` and the starting phase (cycles) of each row
        self.taus = 1.0 / self.bank.row_periods
        self.phase0 = self.bank.row_phases
        self._sums: tuple[int, NDArray[np.complex128]] | None = None
        self.noise = np.asarray(primitive.noise, dtype=float)
        self.row_cost = np.asarray(row_cost, dtype=float)
        self.start_weight = float(start_weight)

    def __len__(self) -> int:
        return 1

    @property
    def n_steps(self) -> int:
        return self.bank.n_steps

    def fit(
        self, y: FloatArray, starts: list[int], lengths: list[NDArray[np.int64]], scale: float
    ) -> list[RhythmicFits]:
        """:func:`fit_rhythmic_starts` with this primitive's noise and row costs.

        The recording's prefix sums are computed on the first call and kept for ``y``.
        """
        if self._sums is None or self._sums[0] != id(y):
            self._sums = (id(y), recording_sums(y, self.bank.periods, self.bank.dt))
        return fit_rhythmic_starts(
            self.bank,
            y,
            self._sums[1],
            starts,
            lengths,
            scale,
            noise=self.noise,
            row_cost=self.row_cost,
            start_weight=self.start_weight,
        )
