"""The fast matcher: Step 2 of Meier, Theodorou and Schaal 2012, compiled.

Every (candidate end, primitive) pair from a start is scored by the stochastic DMP's
likelihood in the limit of vanishing process noise: a primitive's rollout is linear in
its goal, start and start velocity (:mod:`~engine.matching.response`), so each piece is
a least-squares fit over prefix sums (:mod:`~engine.matching.scoring`), run by numba
kernels (:mod:`~engine.matching.kernels`, :mod:`~engine.matching.table_kernels`) on a
library's stacked, memoised tables (:mod:`~engine.matching.bank_stack`,
:mod:`~engine.matching.memo`). :class:`LibraryMatcher` answers the search's questions.
"""

from engine.matching.matcher import LibraryMatcher, PieceMatches

__all__ = ["LibraryMatcher", "PieceMatches"]
