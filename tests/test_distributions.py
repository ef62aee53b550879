import numpy as np
import pytest

from cosearch import (
    Scenario,
    SearchModel,
    make_prior,
    misleading_distribution,
    sample_target,
    surface_cells,
    true_distribution,
    uniform_prior,
)


@pytest.fixture
def furnished(box_dict):
    box_dict["region"]["walls"] = []
    box_dict["region"]["furniture"] = [{"kind": "table", "min": [0, 0, 0], "max": [1, 1, 0.5]}]
    box_dict["target"]["surface_weights"] = {"floor": 1.0, "table": 3.0}
    return SearchModel(Scenario.from_dict(box_dict))


def test_truth_lies_on_surfaces(furnished):
    r = furnished.region
    p = true_distribution(r, {"floor": 1.0, "table": 3.0}, p_out=0.1)
    assert p[-1] == pytest.approx(0.1) and p.sum() == pytest.approx(1.0)
    cells = p[:-1].reshape(r.shape)
    # table occupies ix, iy in {0, 1} at iz = 0; its top surface is iz = 1 there
    assert cells[1, 0, 0] == pytest.approx(3 * cells[0, 5, 7])  # table top vs floor
    assert cells[0, 0, 0] == 0.0  # inside the table
    assert cells[2:].sum() == 0.0 and cells[1, 3, 3] == 0.0  # mid-air


def test_uniform_prior_paper_equation(furnished):
    r = furnished.region
    p = uniform_prior(r, p_out=0.5)
    free = (~r.solid).sum()
    assert p[-1] == 0.5
    np.testing.assert_allclose(p[:-1][~r.solid.ravel()], 0.5 / free)
    assert p[:-1][r.solid.ravel()].sum() == 0.0


def test_prior_mixture_and_reliability_extremes(furnished):
    r = furnished.region
    weights = {"floor": 1.0, "table": 3.0}
    truth = true_distribution(r, weights, 0.1)
    wrong = misleading_distribution(r, surface_cells(r, weights), np.random.default_rng(0))
    exact = make_prior(truth, wrong, reliability=1.0, p_out=0.3)
    np.testing.assert_allclose(exact[:-1], truth[:-1] / 0.9 * 0.7)
    fooled = make_prior(truth, wrong, reliability=0.0, p_out=0.3)
    np.testing.assert_allclose(fooled[:-1], wrong / wrong.sum() * 0.7)
    # the misleading map lives on resting cells only, and ignores their truth weights
    surface = surface_cells(r, weights)
    assert wrong[surface == 0].sum() == 0 and wrong.max() == pytest.approx(1.0)
    half = make_prior(truth, wrong, reliability=0.5, p_out=0.3)
    np.testing.assert_allclose(half, 0.5 * exact + 0.5 * fooled)
    with pytest.raises(ValueError, match="reliability"):
        make_prior(truth, wrong, reliability=1.2, p_out=0.3)


def test_sample_target_follows_distribution():
    rng = np.random.default_rng(0)
    p = np.array([0.7, 0.0, 0.3])
    draws = np.array([sample_target(p, rng) for _ in range(2000)])
    assert not (draws == 1).any()
    assert abs((draws == 2).mean() - 0.3) < 0.04


def test_batched_priors_equal_one_make_prior_per_agent_value_for_value():
    """sample_episode builds every agent's prior in one pass (misleading_rows, prior_rows);
    each row must be exactly what misleading_weights and make_prior give for that agent
    from the same draws, so the batching changes no episode."""
    from cosearch.distributions import (
        misleading_picks,
        misleading_rows,
        misleading_weights,
        prior_rows,
    )

    rng = np.random.default_rng(4)
    centres = rng.random((300, 3)) * [20.0, 15.0, 2.0]  # distances far enough for exp to underflow
    truth = np.append(rng.random(300), 0.3)
    truth /= truth.sum()
    rels, p_outs = [0.0, 0.4, 1.0], [0.1, 0.5, 0.0]
    draws = np.random.default_rng(9)
    picks = np.stack([misleading_picks(centres, draws) for _ in rels])
    rows = misleading_rows(np.ascontiguousarray(centres.T), picks)
    singles = np.random.default_rng(9)
    t = truth[:-1] / truth[:-1].sum()
    priors = prior_rows(t, rows, rels, p_outs)
    for r, (rel, p_out) in enumerate(zip(rels, p_outs, strict=True)):
        wrong = misleading_weights(centres, singles)
        np.testing.assert_array_equal(rows[r], wrong)
        np.testing.assert_array_equal(priors[r], make_prior(truth, wrong, rel, p_out))
    assert (rows == 0).any()  # the far cells' exp underflowed to 0 (the skipped range)
    assert np.all(priors >= 0) and np.allclose(priors.sum(axis=1), 1.0)
