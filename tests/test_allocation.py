import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cosearch import (
    allocation_detection_probability,
    bayes_update,
    lemma1_belief,
    sequential_detection_probability,
)


def test_hand_computed_two_actions_one_cell_overlap():
    p0 = np.array([0.5, 0.3, 0.2])
    B = np.array([[0.5, 0.0], [0.5, 0.5]])
    # cell 0: 1 - 0.5 * 0.5 = 0.75; cell 1: 0.5 -> 0.5 * 0.75 + 0.3 * 0.5
    assert allocation_detection_probability(p0, B) == pytest.approx(0.525)
    assert sequential_detection_probability(p0, B) == pytest.approx(0.525)


def problems(max_n=12, max_q=8):
    return st.integers(1, max_n).flatmap(
        lambda n: st.tuples(
            arrays(np.float64, n + 1, elements=st.floats(0.0, 1.0))
            .filter(lambda a: a.sum() > 1e-3)
            .map(lambda a: a / a.sum()),
            st.integers(1, max_q).flatmap(
                lambda q: arrays(np.float64, (q, n), elements=st.floats(0.0, 0.95))
            ),
        )
    )


@settings(max_examples=80, deadline=None)
@given(problems(), st.randoms(use_true_random=False))
def test_lemma3_order_independence(prob, rnd):
    p0, B = prob
    perm = list(range(B.shape[0]))
    rnd.shuffle(perm)
    a = allocation_detection_probability(p0, B)
    assert allocation_detection_probability(p0, B[perm]) == pytest.approx(a, abs=1e-12)
    assert sequential_detection_probability(p0, B[perm]) == pytest.approx(a, abs=1e-9)


@settings(max_examples=80, deadline=None)
@given(problems())
def test_formula2_equals_formula4(prob):
    p0, B = prob
    assert sequential_detection_probability(p0, B) == pytest.approx(
        allocation_detection_probability(p0, B), abs=1e-9
    )


@settings(max_examples=80, deadline=None)
@given(problems())
def test_lemma1_equals_repeated_updates(prob):
    p0, B = prob
    p = p0
    for b in B:
        p = bayes_update(p, b)
    np.testing.assert_allclose(lemma1_belief(p0, B), p, atol=1e-9)


def test_allocation_rejects_bad_shapes():
    with pytest.raises(ValueError, match="^B "):
        allocation_detection_probability(np.array([0.5, 0.5]), np.array([0.5]))
    with pytest.raises(ValueError, match="^B "):
        allocation_detection_probability(np.array([0.5, 0.5]), np.array([[0.5, 0.2]]))
    with pytest.raises(ValueError, match="^p0 "):
        allocation_detection_probability(np.array([0.5, 0.6]), np.array([[0.5]]))
