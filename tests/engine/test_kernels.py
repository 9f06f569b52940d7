"""The compiled kernels (engine.matching.kernels) agree with their numpy formulations."""

from __future__ import annotations

import numpy as np
import pytest

from engine.matching.matcher import PHASE_OFFSETS
from engine.matching.response import response_bank
from engine.matching.scoring import fit_piece_ends, length_scale, tau_grid
from tests.engine.reference_scoring import reference_fit_piece_ends

DT = 0.01


def _reference_responses(phis, gammas, f):
    """Phi^k, step and forced responses by repeated matrix products (numpy)."""
    n_tau, n_steps, n_dof = f.shape
    hom = np.zeros((n_tau, n_steps, 2, 2))
    step = np.zeros((n_tau, n_steps, 2))
    force = np.zeros((n_tau, n_steps, 2, n_dof))
    hom[:, 0] = np.eye(2)
    for j in range(1, n_steps):
        hom[:, j] = np.einsum("tab,tbc->tac", phis, hom[:, j - 1])
        step[:, j] = np.einsum("tab,tb->ta", phis, step[:, j - 1]) + gammas
        force[:, j] = (
            np.einsum("tab,tbd->tad", phis, force[:, j - 1])
            + gammas[:, :, None] * f[:, j - 1][:, None, :]
        )
    return hom[:, :, 1, 1], hom[:, :, 1, 0], step[:, :, 1], force[:, :, 1, :]


def test_simulated_responses_equal_repeated_matrix_products():
    """The compiled recursion gives the numpy products' values to 1e-12."""
    from engine.matching.response import _transitions
    from engine.matching.table_kernels import simulate_responses

    taus = tau_grid(0.3, 3.0)[::7]
    phis, gammas = _transitions(tuple(taus.tolist()), DT, 25.0, 6.25)
    f = np.random.default_rng(0).normal(size=(taus.shape[0], 120, 3))
    got = simulate_responses(phis, gammas, f)
    want = _reference_responses(phis, gammas, f)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def offset_bank(drawing_library):
    prim = next(p for p in drawing_library if p.name == "semicircle-up")
    taus = tau_grid(0.3, 3.0)
    n = taus.shape[0]
    offsets = np.asarray(PHASE_OFFSETS)
    return prim, response_bank(
        prim, np.tile(taus, offsets.shape[0]), 301, DT, np.repeat(offsets, n)
    )


@pytest.mark.parametrize("learned", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_scoring_equals_the_numpy_formulation(offset_bank, paper_sequence, learned, seed):
    """Same best row, score, theta and misfit as the numpy oracle, for unsorted ends."""
    prim, bank = offset_bank
    seq = paper_sequence(seed)
    y = seq.positions
    rng = np.random.default_rng(seed)
    start = int(rng.integers(0, y.shape[0] - 301))
    lengths = np.unique(rng.integers(31, 301, size=12))
    rng.shuffle(lengths)
    scale = length_scale(y, DT)
    kw = {}
    if learned:
        kw = dict(
            noise=prim.noise,
            anchored=~prim.scaled,
            anchor=prim.delta_g,
            start_velocity=np.array([0.05, -0.02]),
        )
    got = fit_piece_ends(bank, y[start:], lengths, scale, **kw)
    want = reference_fit_piece_ends(bank, y[start:], lengths, scale, **kw)
    np.testing.assert_array_equal(got.lengths, want.lengths)
    np.testing.assert_allclose(got.score, want.score, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(got.tau, want.tau)
    np.testing.assert_array_equal(got.phase0, want.phase0)
    np.testing.assert_allclose(got.theta, want.theta, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(got.misfit, want.misfit, rtol=1e-8, atol=1e-9)
    assert np.isfinite(got.score).sum() >= 3


def test_warm_up_compiles_the_kernels_and_returns_its_duration():
    """warm_up runs every kernel once (so a fresh worker does not pay it on a job)."""
    from engine.matching.kernels import score_pieces, shared_sums
    from engine.matching.table_kernels import bank_tables, factor_tables
    from engine.warmup import warm_up

    seconds = warm_up()
    assert seconds >= 0.0
    for kernel in (bank_tables, factor_tables, score_pieces, shared_sums):
        assert kernel.signatures, f"{kernel.py_func.__name__} was not compiled"


@pytest.mark.parametrize("learned", [True, False])
def test_entries_without_a_factor_are_eliminated_to_the_same_fit(
    offset_bank, paper_sequence, learned
):
    """Where a normal matrix is refused its factor, the kernel solves the kept matrix.

    Every entry is marked refused (its matrix written where the factor would be, as
    ``factor_tables`` does for a nearly singular one): the pivoted elimination must give
    the fits the Cholesky path gives.
    """
    from engine.matching import scoring
    from engine.matching.bank_stack import BankStack, stack_entry
    from engine.matching.table_kernels import normal_matrix

    prim, bank = offset_bank
    y = paper_sequence(1).positions[40:]
    lengths = np.array([60, 95, 130, 170, 220, 290])
    scale = length_scale(y, DT)

    def fits(refuse: bool):
        entry = stack_entry(bank, scoring.R_LO, scoring.R_HI)
        stack = BankStack(entry, scoring.model_constants(), learned=learned)
        stack.append(
            entry, noise=prim.noise if learned else None, anchored=~prim.scaled, anchor=prim.delta_g
        )
        arrays = stack.arrays()
        if refuse:
            t, c = entry.tables, stack.consts
            nz = arrays["noise"][0]
            anc = arrays["anchored"][0]
            factors = np.array(arrays["factors"])
            for r in range(t.lo.shape[0]):
                for k in range(t.lo[r], t.hi[r] + 1):
                    j = t.start[r] + k - t.lo[r]
                    for d in range(nz.shape[0]):
                        factors[0, j, d, 0] = 0.0
                        factors[0, j, d, 1:7] = normal_matrix.py_func(
                            t.xx,
                            j,
                            d,
                            1.0 / stack.taus[r],
                            nz[d],
                            anc[d],
                            learned,
                            c[0],
                            c[1],
                            c[2],
                        )
            stack._stacked = dict(arrays, factors=factors)
        velocities = np.gradient(y, DT, axis=0)
        return scoring.fit_stack_starts(stack, y, [0], [lengths], scale, velocities=velocities)[0]

    want, got = fits(False), fits(True)
    assert np.isfinite(want.score).sum() >= 6
    np.testing.assert_array_equal(got.row, want.row)
    np.testing.assert_allclose(got.score, want.score, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.theta, want.theta, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(got.misfit, want.misfit, rtol=1e-8, atol=1e-9)
