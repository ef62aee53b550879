import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cosearch import Belief, bayes_update, detection_probability


def test_bayes_update_hand_computed():
    p = np.array([0.5, 0.25, 0.25])  # two cells + c_out
    b = np.array([0.5, 0.0])
    # P(f) = 0.25; posterior = (0.25, 0.25, 0.25) / 0.75
    assert detection_probability(p, b) == pytest.approx(0.25)
    np.testing.assert_allclose(bayes_update(p, b), [1 / 3, 1 / 3, 1 / 3])


def test_bayes_update_does_not_modify_input():
    p = np.array([0.2, 0.3, 0.5])
    before = p.copy()
    bayes_update(p, np.array([0.9, 0.1]))
    np.testing.assert_array_equal(p, before)


def test_outside_cell_grows_after_failure():
    p = np.array([0.4, 0.4, 0.2])
    q = bayes_update(p, np.array([1.0, 0.0]))
    np.testing.assert_allclose(q, [0.0, 0.4 / 0.6, 0.2 / 0.6])


@pytest.mark.parametrize(
    ("p", "b", "word"),
    [
        ([0.5, 0.6, 0.1], [0.1, 0.1], "sum to 1"),
        ([0.5, -0.1, 0.6], [0.1, 0.1], "non-negative"),
        ([0.5, np.nan, 0.5], [0.1, 0.1], "finite"),
        ([0.5, 0.5, 0.0], [0.1, 1.5], "[0, 1]"),
        ([0.5, 0.5, 0.0], [0.1, -0.5], "[0, 1]"),
        ([0.5, 0.5, 0.0], [0.1, 0.1, 0.1], "columns"),
        ([[0.5, 0.5]], [0.1], "1-D"),
    ],
)
def test_bad_inputs_raise_naming_argument(p, b, word):
    for fn in (bayes_update, detection_probability):
        with pytest.raises(ValueError, match=r"^(p|b) ") as err:
            fn(np.array(p), np.array(b))
        assert word in str(err.value)


def test_certain_detection_cannot_fail():
    with pytest.raises(ValueError, match="certainty"):
        bayes_update(np.array([1.0, 0.0]), np.array([1.0]))


def beliefs(n):
    return (
        arrays(np.float64, n + 1, elements=st.floats(0.0, 1.0))
        .filter(lambda a: a.sum() > 1e-3)
        .map(lambda a: a / a.sum())
    )


@settings(max_examples=60, deadline=None)
@given(
    data=st.data(),
    n=st.integers(1, 30),
    steps=st.integers(1, 40),
)
def test_beliefs_stay_distributions(data, n, steps):
    p = data.draw(beliefs(n))
    lazy = Belief(p)
    for _ in range(steps):
        b = data.draw(arrays(np.float64, n, elements=st.floats(0.0, 0.99)))
        p = bayes_update(p, b)
        idx = np.flatnonzero(b)
        lazy.update(idx, b[idx])
        assert np.all(p >= 0)
        assert abs(p.sum() - 1) < 1e-9
        q = lazy.probabilities()
        assert np.all(q >= 0)
        assert abs(q.sum() - 1) < 1e-9
        np.testing.assert_allclose(q, p, atol=1e-9)


def test_lazy_belief_mass_tracks_product_and_rescales():
    n = 50
    p0 = np.full(n + 1, 1.0 / (n + 1))
    lazy = Belief(p0)
    idx = np.arange(n)
    vals = np.full(n, 0.999)
    for _ in range(40):  # mass falls 1e-120-fold: many rescales
        lazy.update(idx, vals)
    expected_inside = n / (n + 1) * (0.001**40)
    assert lazy.mass == pytest.approx(expected_inside + 1 / (n + 1), rel=1e-9)
    assert lazy.outside_probability() == pytest.approx(1.0, abs=1e-9)


def test_lazy_belief_update_returns_p_f_and_scores_sparse():
    from scipy import sparse

    p = np.array([0.1, 0.2, 0.3, 0.4])
    lazy = Belief(p)
    B = sparse.csr_matrix(np.array([[0.5, 0.0, 0.2], [0.0, 1.0, 0.0]]))
    np.testing.assert_allclose(lazy.score(B), [0.05 + 0.06, 0.2])
    assert lazy.update(np.array([0, 2]), np.array([0.5, 0.2])) == pytest.approx(0.11)
    np.testing.assert_allclose(lazy.probabilities(), bayes_update(p, np.array([0.5, 0, 0.2])))


def test_deep_decay_flushes_subnormals_and_stays_normalised():
    p0 = np.array([0.5, 0.25, 0.25])
    lazy = Belief(p0)
    for _ in range(2000):
        lazy.update(np.array([0]), np.array([0.5]))
    q = lazy.probabilities()
    assert q[0] == 0.0  # 0.5**2000 relative mass is flushed, not left subnormal
    np.testing.assert_allclose(q, [0.0, 0.5, 0.5])


@settings(max_examples=40, deadline=None)
@given(data=st.data(), n=st.integers(2, 30), steps=st.integers(1, 20))
def test_belief_over_a_support_equals_the_full_belief(data, n, steps):
    support = data.draw(arrays(bool, n, elements=st.booleans()).filter(lambda s: s.any()))
    cells = np.flatnonzero(support)
    p = data.draw(beliefs(n))
    p[:-1][~support] = 0.0
    p[-1] += 0.01  # keeps some mass when the draw put all of it off the support
    p /= p.sum()
    full, small = Belief(p), Belief(p, cells)
    position = np.cumsum(support) - 1
    for _ in range(steps):
        b = data.draw(arrays(np.float64, n, elements=st.floats(0.0, 0.99)))
        idx = np.flatnonzero(b * support)
        assert small.update(position[idx], b[idx]) == pytest.approx(full.update(idx, b[idx]))
        np.testing.assert_allclose(small.probabilities(), full.probabilities(), atol=1e-12)
        np.testing.assert_allclose(small.cell_probabilities(), full.cell_probabilities())
        assert small.mass == pytest.approx(full.mass, rel=1e-9)
    assert small.n == full.n == n
    assert small.copy().probabilities().shape == (n + 1,)


def test_belief_over_a_support_rejects_bad_cells():
    p = np.array([0.25, 0.25, 0.25, 0.25])
    with pytest.raises(ValueError, match="mass 0.25 off the given cells"):
        Belief(p, np.array([0, 1]))
    with pytest.raises(ValueError, match="sorted 1-D array of distinct"):
        Belief(p, np.array([2, 0, 1]))
    with pytest.raises(ValueError, match=r"must lie in \[0, 3\), got \[0, 5\]"):
        Belief(p, np.array([0, 1, 2, 5]))
    from scipy import sparse

    small = Belief(np.array([0.5, 0.0, 0.25, 0.25]), np.array([0, 2]))
    B = sparse.csr_matrix(np.array([[0.5, 1.0, 0.2]]))
    np.testing.assert_allclose(small.score(B), [0.25 + 0.05])


@pytest.mark.parametrize("cells", [None, np.array([0, 2, 3])])
def test_cell_probabilities_written_into_a_row_equal_a_new_array(cells):
    p = np.array([0.2, 0.0, 0.3, 0.1, 0.4]) if cells is not None else np.full(5, 0.2)
    belief = Belief(p, cells)
    rows = np.full((2, 2, 2), 7.0, dtype=np.float32)  # stale values the write must clear
    row = rows[1]
    assert belief.cell_probabilities(np.float32, out=row) is row
    np.testing.assert_array_equal(rows[1].ravel(), belief.cell_probabilities(np.float32))
    assert (rows[0] == 7.0).all()  # only the given row was written
    with pytest.raises(ValueError, match="4 contiguous values, got shape"):
        belief.cell_probabilities(np.float32, out=np.zeros((2, 2), np.float32).T)
    with pytest.raises(ValueError, match="4 contiguous values, got shape"):
        belief.cell_probabilities(np.float32, out=np.zeros(5, np.float32))


def test_a_reset_builds_the_team_belief_the_checked_constructor_would():
    """The reset path skips Belief's O(n) checks (its prior is a distribution on the support
    by construction); the weights and total must be those of the checked constructor."""
    from cosearch import SearchModel, load_scenario
    from cosearch.events import EventSearch

    model = SearchModel(load_scenario("office"))
    search = EventSearch(model)
    for seed in range(3):
        search.reset(np.random.default_rng(seed))
        checked = Belief(search.p0, model.detection.support_cells)
        np.testing.assert_array_equal(search.team._w, checked._w)
        assert search.team._total == checked._total and search.team.mass == checked.mass
        np.testing.assert_array_equal(search.team.probabilities(), checked.probabilities())
