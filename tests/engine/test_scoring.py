"""Linear responses and closed-form piece scoring.

(:mod:`engine.matching.response`, :mod:`engine.matching.scoring`)
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from engine.matching import scoring
from engine.matching.matcher import LEARNED_STACKS_KEPT, LibraryMatcher, cached_entry
from engine.matching.response import response_bank
from engine.matching.scoring import fit_piece_ends, length_scale, tau_grid
from engine.primitives.primitive import Primitive
from engine.primitives.rollout import rollout
from engine.primitives.training import train_primitive
from fixtures import drawing

DT = drawing.DT
N_STEPS = 200


@pytest.fixture(scope="module")
def mixed_primitive(drawing_library) -> Primitive:
    """semicircle-up: x travels (scaled), y bumps and returns (unscaled)."""
    prim = next(p for p in drawing_library if p.name == "semicircle-up")
    assert prim.scaled.tolist() == [True, False]
    return prim


@pytest.fixture(scope="module")
def taus() -> np.ndarray:
    return tau_grid(0.3, 3.0)


@pytest.fixture(scope="module")
def bank(mixed_primitive, taus):
    return response_bank(mixed_primitive, taus, N_STEPS, DT)


THETA = np.array([[0.1, 0.02, 0.05], [0.03, 0.01, -0.02]])  # (g, p0, v0) per DOF


def _piece(prim, tau, theta=THETA, n=None):
    n = int(round(1.0 / tau / DT)) + 1 if n is None else n
    return rollout(
        prim,
        start=theta[:, 1],
        goal=theta[:, 0],
        duration=1.0 / tau,
        dt=DT,
        n_steps=n,
        start_velocity=theta[:, 2],
    )


@pytest.mark.parametrize("i", [0, 37, 91])
def test_response_design_reproduces_rollout(mixed_primitive, bank, taus, i):
    """p_k = design[k] . (g, p0, v0) + offset[k] equals dmp.rollout at every step (1e-12 m)."""
    r = _piece(mixed_primitive, taus[i], n=N_STEPS)
    pred = np.einsum("kdj,dj->kd", bank.design[i], THETA) + bank.offset[i]
    np.testing.assert_allclose(pred, r, atol=1e-12)


def test_response_bank_shapes(bank, taus):
    """The bank holds (G, P, V) per tau, step and DOF, and F per tau, step and DOF."""
    assert bank.design.shape == (taus.shape[0], N_STEPS, 2, 3)
    assert bank.offset.shape == (taus.shape[0], N_STEPS, 2)
    assert bank.n_steps == N_STEPS
    # A scaled DOF has no free offset; every DOF starts at p0 exactly.
    np.testing.assert_array_equal(bank.offset[:, :, 0], 0.0)
    np.testing.assert_allclose(bank.design[:, 0, :, :], np.broadcast_to([0, 1, 0], (92, 2, 3)))


def test_constant_goal_and_start_is_a_rest_state(bank):
    """G_k + P_k = 1: a DMP started at rest at its goal stays there (needed for offsets)."""
    np.testing.assert_allclose(bank.design[..., 0] + bank.design[..., 1], 1.0, atol=1e-10)


def test_tau_grid_covers_the_duration_window():
    """The geometric grid spans R_LO / max_duration .. R_HI / min_duration with ratio 1.03."""
    g = tau_grid(0.3, 3.0)
    assert g[0] == pytest.approx(scoring.R_LO / 3.0)
    assert g[-1] >= scoring.R_HI / 0.3
    np.testing.assert_allclose(g[1:] / g[:-1], 1.03)


@pytest.mark.parametrize("i", [35, 55, 80])
def test_fit_recovers_tau_goal_and_start_of_noiseless_rollout(mixed_primitive, bank, taus, i):
    """A noiseless rollout at a grid tau gives back that tau and (g, p0) to 1e-6 of its extent."""
    y = _piece(mixed_primitive, taus[i])
    h = y.shape[0]
    fits = fit_piece_ends(bank, y, np.array([h]), length_scale(y, DT))
    assert fits.tau[0] == taus[i]
    ext = np.ptp(y, axis=0).max()
    np.testing.assert_allclose(fits.theta[0, :, :2], THETA[:, :2], atol=1e-6 * ext)
    np.testing.assert_allclose(fits.theta[0, :, 2], THETA[:, 2], rtol=1e-3)


def _naive_ml(bank, y, lengths, scale):
    """Per-end, per-tau, per-DOF least squares with R at its ML value (no prefix sums)."""
    n_dof = y.shape[1]
    floor = (scoring.FLOOR_RATIO * scale) ** 2
    best = []
    for h in lengths:
        cands = []
        for t, tau in enumerate(bank.taus):
            cover = tau * (h - 1) * bank.dt
            if not scoring.R_LO <= cover <= scoring.R_HI:
                continue
            theta = np.empty((n_dof, 3))
            per_dof = []
            for d in range(n_dof):
                x = bank.design[t, :h, d, :]
                target = y[:h, d] - bank.offset[t, :h, d]
                theta[d] = np.linalg.lstsq(x, target, rcond=None)[0]
                r = np.sum((target - x @ theta[d]) ** 2) / h
                per_dof.append(-0.5 * np.log(2 * np.pi * np.e * (r + floor) / scale**2))
            cands.append((float(np.mean(per_dof)), tau, theta))
        best.append(max(cands, key=lambda c: c[0]))
    return best


def _naive_learned(bank, y, lengths, scale, noise, anchored, anchor, v_obs):
    """Per-end least squares with the start/goal priors written as extra weighted rows."""
    n_dof = y.shape[1]
    noise = np.maximum(noise, scoring.NOISE_FLOOR)
    best = []
    for h in lengths:
        ext = np.ptp(y[:h], axis=0).max()
        cands = []
        for t, tau in enumerate(bank.taus):
            cover = tau * (h - 1) * bank.dt
            if not scoring.R_LO <= cover <= scoring.R_HI:
                continue
            theta = np.empty((n_dof, 3))
            per_dof = []
            for d in range(n_dof):
                rows = [bank.design[t, :h, d, :]]
                rhs = [y[:h, d] - bank.offset[t, :h, d]]
                w_p = scoring.START_WEIGHT
                w_v = noise[d] * (1.0 / tau) ** 2 / scoring.VELOCITY_PRIOR**2
                rows += [np.sqrt(w_p) * np.array([[0, 1, 0]]), np.sqrt(w_v) * np.array([[0, 0, 1]])]
                rhs += [np.sqrt(w_p) * y[:1, d], np.sqrt(w_v) * v_obs[d : d + 1]]
                if anchored[d]:
                    w_g = noise[d] / scoring.GOAL_PRIOR**2
                    rows.append(np.sqrt(w_g) * np.array([[1, -1, 0]]))
                    rhs.append(np.sqrt(w_g) * anchor[d : d + 1])
                x, target = np.vstack(rows), np.concatenate(rhs)
                theta[d] = np.linalg.lstsq(x, target, rcond=None)[0]
                sse = np.sum((target - x @ theta[d]) ** 2)
                var = noise[d] * ext**2
                per_dof.append(-0.5 * (np.log(2 * np.pi * var / scale**2) + sse / (h * var)))
            cands.append((float(np.mean(per_dof)), tau, theta))
        best.append(max(cands, key=lambda c: c[0]))
    return best


@pytest.fixture(scope="module")
def noisy_piece(mixed_primitive, taus):
    """A rollout at tau = taus[40] with 1 mm Gaussian noise (seeded) and 40 more samples."""
    rng = np.random.default_rng(3)
    y = _piece(mixed_primitive, taus[40], n=156)
    return y + 1e-3 * rng.standard_normal(y.shape)


LENGTHS = np.array([96, 105, 116, 121, 130])


def test_all_ends_at_once_equal_naive_least_squares(bank, noisy_piece):
    """The prefix-sum fit of several ends equals a naive lstsq per end (score to 1e-5).

    The engine adds a ridge of 1e-9 trace(X^T X) to the normal equations, which moves
    scores by about 2e-6 here; the naive reference solves the exact least squares.
    """
    y = noisy_piece
    scale = length_scale(y, DT)
    fits = fit_piece_ends(bank, y, LENGTHS, scale)
    ref = _naive_ml(bank, y, LENGTHS, scale)
    ext = np.ptp(y, axis=0).max()
    for e, (score, tau, theta) in enumerate(ref):
        assert fits.score[e] == pytest.approx(score, abs=1e-5)
        assert fits.tau[e] == tau
        np.testing.assert_allclose(fits.theta[e, :, :2], theta[:, :2], atol=1e-6 * ext)


def test_ends_fitted_together_equal_ends_fitted_separately(bank, noisy_piece):
    """Fitting five ends in one call gives each end's fit alone, to rounding."""
    y = noisy_piece
    scale = length_scale(y, DT)
    together = fit_piece_ends(bank, y, LENGTHS, scale)
    for e, h in enumerate(LENGTHS):
        alone = fit_piece_ends(bank, y, np.array([h]), scale)
        assert together.score[e] == pytest.approx(alone.score[0], abs=1e-10)
        assert together.tau[e] == alone.tau[0]


def test_learned_noise_fit_equals_naive_prior_rows(mixed_primitive, bank, noisy_piece):
    """With a learned R and the start/goal priors, the fit equals augmented naive lstsq."""
    y = noisy_piece
    scale = length_scale(y, DT)
    v_obs = np.array([0.04, -0.01])
    anchored = ~mixed_primitive.scaled
    kw = dict(
        noise=mixed_primitive.noise,
        anchored=anchored,
        anchor=mixed_primitive.delta_g,
        start_velocity=v_obs,
    )
    fits = fit_piece_ends(bank, y, LENGTHS, scale, **kw)
    ref = _naive_learned(
        bank, y, LENGTHS, scale, mixed_primitive.noise, anchored, mixed_primitive.delta_g, v_obs
    )
    ext = np.ptp(y, axis=0).max()
    for e, (score, tau, theta) in enumerate(ref):
        assert fits.score[e] == pytest.approx(score, abs=1e-5)
        assert fits.tau[e] == tau
        np.testing.assert_allclose(fits.theta[e, :, :2], theta[:, :2], atol=1e-6 * ext)


def test_inadmissible_lengths_score_minus_infinity(bank, noisy_piece):
    """A piece shorter than R_LO of every grid duration gets -inf (4 samples, 0.03 s)."""
    fits = fit_piece_ends(bank, noisy_piece, np.array([4]), 1.0)
    assert fits.score[0] == -np.inf


def test_length_scale_of_a_ramp():
    """RMS displacement over 1 s of a 2-DOF ramp at 3 and 4 m/s: sqrt((9 + 16) / 2) m."""
    t = np.arange(301) * DT
    y = np.stack([3 * t, 4 * t], axis=1)
    assert length_scale(y, DT) == pytest.approx(np.sqrt(12.5), rel=1e-12)
    assert length_scale(1000 * y, DT) == pytest.approx(1000 * np.sqrt(12.5), rel=1e-12)


@pytest.mark.parametrize("learned", [False, True])
def test_score_is_the_same_in_metres_and_millimetres(drawing_demonstrations, taus, learned):
    """A piece and a primitive in mm score as in m (the scale A follows the unit), to 1e-8."""
    demos = drawing_demonstrations["semicircle-up"]
    prim_m = train_primitive(demos, DT, name="m")
    prim_mm = train_primitive([1000 * d for d in demos], DT, name="mm")
    y_m = _piece(prim_m, taus[40], n=156)
    y_m = y_m + 1e-3 * np.random.default_rng(4).standard_normal(y_m.shape)
    out = []
    for prim, y in ((prim_m, y_m), (prim_mm, 1000 * y_m)):
        bank = response_bank(prim, taus, N_STEPS, DT)
        kw = {}
        if learned:
            kw = dict(noise=prim.noise, anchored=~prim.scaled, anchor=prim.delta_g)
        out.append(fit_piece_ends(bank, y, LENGTHS, length_scale(y, DT), **kw))
    assert length_scale(1000 * y_m, DT) == pytest.approx(1000 * length_scale(y_m, DT))
    np.testing.assert_allclose(out[1].score, out[0].score, rtol=1e-8, atol=1e-8)
    np.testing.assert_array_equal(out[1].tau, out[0].tau)
    np.testing.assert_allclose(out[1].theta, 1000 * out[0].theta, rtol=1e-6, atol=1e-9)


def _offset_fits(prim, bank, y, c, learned):
    kw = {}
    if learned:
        kw = dict(noise=prim.noise, anchored=~prim.scaled, anchor=prim.delta_g)
    return fit_piece_ends(bank, y + c, LENGTHS, length_scale(y + c, DT), **kw)


@pytest.mark.parametrize("learned", [False, True])
def test_small_offset_keeps_tau_and_shifts_goal_and_start(
    mixed_primitive, bank, noisy_piece, learned
):
    """Adding (0.07, -0.13) m (about the piece's extent) keeps tau; g and p0 move by it."""
    c = np.array([0.07, -0.13])
    a = _offset_fits(mixed_primitive, bank, noisy_piece, 0.0, learned)
    b = _offset_fits(mixed_primitive, bank, noisy_piece, c, learned)
    np.testing.assert_array_equal(b.tau, a.tau)
    np.testing.assert_allclose(b.theta[:, :, 0], a.theta[:, :, 0] + c, atol=1e-6)
    np.testing.assert_allclose(b.theta[:, :, 1], a.theta[:, :, 1] + c, atol=1e-6)
    np.testing.assert_allclose(b.score, a.score, atol=1e-4)


@pytest.mark.parametrize("learned", [False, True])
def test_constant_offset_leaves_the_score_unchanged(mixed_primitive, bank, noisy_piece, learned):
    """Adding (10, -10) m to a piece leaves its score unchanged (to 1e-6)."""
    c = np.array([10.0, -10.0])
    a = _offset_fits(mixed_primitive, bank, noisy_piece, 0.0, learned)
    b = _offset_fits(mixed_primitive, bank, noisy_piece, c, learned)
    np.testing.assert_array_equal(b.tau, a.tau)
    np.testing.assert_allclose(b.score, a.score, atol=1e-6)


def test_matcher_answers_a_subset_of_cached_ends_as_a_fresh_matcher_would(
    drawing_library, noisy_piece
):
    y = np.vstack([noisy_piece, noisy_piece[1:] - noisy_piece[0] + noisy_piece[-1]])

    def matcher():
        m = LibraryMatcher(
            y, drawing.DT, length_scale(y, drawing.DT), min_duration=0.3, max_duration=3.0
        )
        m.extend(drawing_library[:4])
        return m

    ends = np.arange(40, 290, 7)
    subset = ends[[1, 4, 5, 9]]
    warm = matcher()
    warm.match_many([(3, ends)])
    got = warm.match(3, subset)
    want = matcher().match(3, subset)
    assert np.array_equal(got.ends, subset)
    for name in ("score", "tau", "best_theta", "misfit", "phase0"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    # a request holding an end the cache lacks is computed, not sliced
    other = np.array([41, 47])
    np.testing.assert_array_equal(warm.match(3, other).score, matcher().match(3, other).score)


def test_bank_cache_reuses_equal_primitives_and_never_an_edited_one(mixed_primitive, taus):
    phase0 = np.zeros_like(taus)
    first = cached_entry(mixed_primitive, taus, 120, drawing.DT, phase0)
    copy = replace(mixed_primitive, weights=mixed_primitive.weights.copy())
    assert cached_entry(copy, taus, 120, drawing.DT, phase0) is first
    edited = replace(mixed_primitive, weights=mixed_primitive.weights * 1.01)
    other = cached_entry(edited, taus, 120, drawing.DT, phase0)
    assert other is not first and other.key != first.key
    assert not np.array_equal(other.force, first.force)
    assert cached_entry(mixed_primitive, taus[:-1], 120, drawing.DT, phase0[:-1]) is not first
    assert cached_entry(mixed_primitive, taus, 120, drawing.DT, phase0 + 0.07) is not first


def test_matches_extended_by_added_primitives_equal_fresh_matches(drawing_library, noisy_piece):
    y = np.vstack([noisy_piece, noisy_piece[1:] - noisy_piece[0] + noisy_piece[-1]])

    def matcher(prims):
        m = LibraryMatcher(
            y, drawing.DT, length_scale(y, drawing.DT), min_duration=0.3, max_duration=3.0
        )
        m.extend(prims)
        return m

    ends = np.arange(40, 290, 9)
    grown = matcher(drawing_library[:3])
    before = grown.match(3, ends)
    for p in drawing_library[3:]:
        grown.add(p, cache=False)
    got = grown.match(3, ends)
    want = matcher(drawing_library).match(3, ends)
    assert got.score.shape[0] == len(drawing_library) > before.score.shape[0]
    # learned primitives beyond the few kept built were rebuilt for this request
    built = [i for i in grown._learned if grown._stacks[i] is not None]
    assert len(grown._learned) > LEARNED_STACKS_KEPT == len(built)
    for name in ("score", "tau", "misfit", "phase0"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    np.testing.assert_allclose(got.best_theta, want.best_theta, rtol=1e-12, atol=1e-12)
    # some ends change their best primitive, so the kept fits were really replaced
    assert np.any(got.best()[0] != before.best()[0])
