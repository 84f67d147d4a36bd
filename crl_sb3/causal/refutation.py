"""Refuting an estimated effect: DoWhy's placebo-treatment and data-subset refuters, reproducibly seeded.

Each (action, refuter) pair draws from its own generator ([`refuter_seed`][]), so the refutations
of [`estimate_cate`][crl_sb3.causal.effects.estimate_cate] are the same whatever order or process
they run in.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from crl_sb3.envs.spaces import ACTION_NAMES

#: the refuters, each with its DoWhy arguments (their order is part of the seed derivation)
REFUTERS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("placebo_treatment_refuter", {"placebo_type": "permute"}),
    ("data_subset_refuter", {"subset_fraction": 0.8}),
)


def refuter_seed(random_state: int, action: int, refuter: str) -> int:
    """The seed of one refuter's generator for one action's effect.

    Derived with a ``SeedSequence`` from ``(random_state, action, refuter index)``, so every
    (action, refuter) pair has its own stream and the result does not depend on the order or the
    process the refutations run in.
    """
    index = [name for name, _ in REFUTERS].index(refuter)
    return int(np.random.SeedSequence([random_state, action, index]).generate_state(1)[0])


def _refute_one(
    model: Any,
    estimand: Any,
    estimate: Any,
    action: int,
    method: str,
    kwargs: dict[str, Any],
    simulations: int,
    random_state: int,
) -> dict[str, Any]:
    """One DoWhy refuter of one action's average effect, from its own seeded generator.

    DoWhy's own seeding does not make refuters reproducible: ``random_seed`` seeds NumPy's
    *global* generator (which joblib's worker processes do not share), and an integer
    ``random_state`` gives every data-subset simulation the same subset. A ``RandomState``
    object passed as ``random_state``, with the simulations run in one process (``n_jobs=1``),
    is drawn from in sequence: distinct permutations / subsets, the same ones every run. One
    BLAS thread: the refits' sums then run in one order, in the caller's process or in a joblib
    worker (which gets fewer BLAS threads), so ``n_jobs`` does not move the last bits.
    """
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped, unused-ignore]

    with warnings.catch_warnings(), threadpool_limits(limits=1):
        warnings.simplefilter("ignore")  # DoWhy and EconML warn at length about defaults (also in workers)
        rng = np.random.RandomState(refuter_seed(random_state, action, method))
        ref = model.refute_estimate(
            estimand, estimate, method_name=method, num_simulations=simulations, random_state=rng, n_jobs=1, **kwargs
        )
    p = ref.refutation_result.get("p_value") if isinstance(ref.refutation_result, dict) else None
    return {
        "action": ACTION_NAMES[action],
        "refuter": method,
        "estimated_effect": float(ref.estimated_effect),
        "new_effect": float(ref.new_effect),
        "p_value": None if p is None else float(p),
        "simulations": simulations,
    }


def refute_effects(
    model: Any, estimand: Any, estimates: dict[int, Any], simulations: int, random_state: int, n_jobs: int
) -> list[dict[str, Any]]:
    """Every refuter of every action's average effect: one job each, on ``n_jobs`` joblib workers.

    :param model: DoWhy's causal model the effects were estimated on.
    :param estimand: its identified estimand.
    :param estimates: per action (in the order the results are listed), DoWhy's estimate of its effect.
    :param simulations: simulations per refuter and action.
    :param random_state: the seed every refuter's generator is derived from ([`refuter_seed`][]).
    :param n_jobs: joblib workers (the results do not depend on it).
    :return: a record per action and refuter, in the order of ``estimates`` then [`REFUTERS`][].
    """
    jobs = [(a, method, kwargs) for a in estimates for method, kwargs in REFUTERS]
    if n_jobs == 1:
        return [_refute_one(model, estimand, estimates[a], a, m, kw, simulations, random_state) for a, m, kw in jobs]
    from joblib import Parallel, delayed  # type: ignore[import-untyped, unused-ignore]

    # joblib returns the results in the order of the jobs, whichever worker ran them
    return list(
        Parallel(n_jobs=n_jobs)(
            delayed(_refute_one)(model, estimand, estimates[a], a, m, kw, simulations, random_state)
            for a, m, kw in jobs
        )
    )
