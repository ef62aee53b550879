import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import sparse

from cosearch import (
    ExaminationMaps,
    coordination,
    external_stimulus,
    fuse_priors,
    sensed_examination,
    sensible_probability,
    update_distance_weights,
)


def test_examination_maps_count_broadcasts_of_others():
    e = ExaminationMaps(m=3, n=5)
    e.receive(1, np.array([0, 1]))
    e.receive(2, np.array([1, 4]))
    e.receive(1, np.array([1]))
    e.receive(0, np.array([3]))
    # agent 0's maps of agents 1 and 2
    np.testing.assert_array_equal(e.of(0, 1), [1, 2, 0, 0, 0])
    np.testing.assert_array_equal(e.of(0, 2), [0, 1, 0, 0, 1])
    np.testing.assert_array_equal(e.others(0), [1, 3, 0, 0, 1])  # its own look at 3 excluded
    np.testing.assert_array_equal(e.others(1), [0, 1, 0, 1, 1])
    np.testing.assert_array_equal(e.others_at(2, np.array([1, 3])), [2, 1])
    with pytest.raises(ValueError, match="itself"):
        e.of(0, 0)
    with pytest.raises(ValueError, match="sender"):
        e.receive(3, np.array([0]))


def test_external_stimulus_eq6_single_and_batched():
    others = np.array([1, 3, 0, 0, 1])
    assert external_stimulus(np.array([1, 4]), others) == 4.0
    omega = sparse.csr_matrix(np.array([[0.2, 0.5, 0, 0, 0], [0, 0, 0.9, 0, 0.1]]))
    np.testing.assert_array_equal(external_stimulus(omega, others), [4.0, 1.0])


def test_sensed_sphere_terms_eq7():
    p = np.array([0.1, 0.2, 0.3, 0.4])
    others = np.array([2, 0, 5])
    sensed = np.array([0, 2])
    assert sensible_probability(p, sensed) == pytest.approx(0.4)
    assert sensed_examination(others, sensed) == 7.0


def test_coordination_eq9():
    d = coordination([0.0, 0.0], np.array([[3.0, 4.0], [0.0, 1.0]]), np.array([0.25, 0.75]))
    assert d[0] == pytest.approx(0.25 * 5 + 0.75 * 1)
    many = coordination(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([[3.0, 4.0]]), [1.0])
    np.testing.assert_allclose(many, [5.0, 0.0])


def test_distance_weight_update_hand_case():
    w = np.array([0.5, 0.5])
    new = update_distance_weights(w, np.array([1.0, 3.0]), delta=0.5)
    np.testing.assert_allclose(new, [0.5 * 0.5 + 0.5 * 0.25, 0.5 * 0.5 + 0.5 * 0.75])
    with pytest.raises(ValueError, match="delta"):
        update_distance_weights(w, np.array([1.0, 3.0]), delta=1.5)
    with pytest.raises(ValueError, match="^weights"):
        update_distance_weights(np.array([0.5, 0.6]), np.array([1.0, 3.0]), delta=0.5)


@settings(max_examples=50, deadline=None)
@given(
    st.integers(2, 6).flatmap(
        lambda m: st.tuples(
            arrays(np.float64, m - 1, elements=st.floats(0.01, 1.0)),
            arrays(np.float64, m - 1, elements=st.floats(0.0, 10.0)),
            st.floats(0.0, 1.0),
        )
    )
)
def test_distance_weights_stay_a_distribution(args):
    w, dist, delta = args
    new = update_distance_weights(w / w.sum(), dist, delta)
    assert np.all(new >= 0) and new.sum() == pytest.approx(1.0)


@settings(max_examples=50, deadline=None)
@given(
    st.integers(1, 5).flatmap(
        lambda m: st.tuples(
            arrays(np.float64, (m, 7), elements=st.floats(0.01, 1.0)),
            arrays(np.float64, m, elements=st.floats(0.0, 1.0)).filter(lambda a: a.sum() > 0),
        )
    )
)
def test_fuse_priors_sums_to_one(args):
    priors, w = args
    priors = priors / priors.sum(axis=1, keepdims=True)
    fused = fuse_priors(priors, w / w.sum())
    assert np.all(fused >= 0) and fused.sum() == pytest.approx(1.0, abs=1e-12)


def test_fuse_priors_validates_weights():
    priors = np.array([[0.5, 0.5], [0.2, 0.8]])
    np.testing.assert_allclose(fuse_priors(priors, np.array([0.5, 0.5])), [0.35, 0.65])
    with pytest.raises(ValueError, match="^weights must sum to 1"):
        fuse_priors(priors, np.array([0.5, 0.6]))
    with pytest.raises(ValueError, match="^weights must be non-negative"):
        fuse_priors(priors, np.array([1.5, -0.5]))
    with pytest.raises(ValueError, match="one entry per prior"):
        fuse_priors(priors, np.array([1.0]))
    with pytest.raises(ValueError, match=r"^priors\[1\]"):
        fuse_priors(np.array([[0.5, 0.5], [0.2, 0.7]]), np.array([0.5, 0.5]))


def test_others_fraction_is_e_over_one_plus_e():
    """The env's examined map (envs/encoding.py) over the core's change record."""
    from cosearch.envs.encoding import ExaminedEncoding

    exam = ExaminationMaps(3, 4)
    enc = ExaminedEncoding(3, 4)
    exam.receive(0, np.array([0, 1]))
    exam.receive(1, np.array([1]))
    exam.receive(1, np.array([1, 3]))
    # agent 2 sees E = (1, 3, 0, 1); agent 1 sees only agent 0's broadcast, E = (1, 1, 0, 0)
    np.testing.assert_allclose(enc.read(exam, 2), [0.5, 0.75, 0.0, 0.5])
    np.testing.assert_allclose(enc.read(exam, 1), [0.5, 0.5, 0.0, 0.0])
    assert enc.read(exam, 0).dtype == np.float32


def test_others_fraction_stays_equal_to_a_fresh_computation():
    from cosearch.envs.encoding import ExaminedEncoding

    rng = np.random.default_rng(5)
    m, n = 4, 60
    exam = ExaminationMaps(m, n)
    enc = ExaminedEncoding(m, n)
    for step in range(300):
        if step == 150:
            exam.reset()
        exam.receive(int(rng.integers(m)), np.sort(rng.choice(n, 12, replace=False)))
        i = int(rng.integers(m))  # agents read at irregular times, some rarely
        if rng.random() < 0.5:
            e = exam.others(i).astype(np.float64)
            if rng.random() < 0.5:
                got = enc.read(exam, i)
            else:  # into a row of a batch, as the vector env reads it
                got = np.full((3, n), np.nan, np.float32)[1]
                assert enc.read(exam, i, out=got) is got
            np.testing.assert_allclose(got, e / (1 + e), rtol=1e-6)
    for i in range(m):
        e = exam.others(i).astype(np.float64)
        np.testing.assert_allclose(enc.read(exam, i), e / (1 + e), rtol=1e-6)
    for _ in range(ExaminationMaps._MAX_STALE + 5):  # agent 0 never reads: full recompute
        exam.receive(1, np.sort(rng.choice(n, 12, replace=False)))
    assert exam._stale[0] is None
    e = exam.others(0).astype(np.float64)
    np.testing.assert_allclose(enc.read(exam, 0), e / (1 + e), rtol=1e-6)
    assert exam._stale[0] == []


def test_examined_map_refuses_an_out_it_cannot_write_through():
    from cosearch.envs.encoding import ExaminedEncoding

    exam = ExaminationMaps(2, 6)
    enc = ExaminedEncoding(2, 6)
    exam.receive(0, np.array([1, 2]))
    split = np.zeros((2, 6), np.float32)[:, :3]  # 6 values in two pieces: a reshape copies
    with pytest.raises(ValueError, match=r"out must be 6 contiguous values, got shape \(2, 3\)"):
        enc.read(exam, 1, out=split)
    with pytest.raises(ValueError, match=r"got shape \(5,\)"):
        enc.read(exam, 1, out=np.zeros(5, np.float32))
    strided = np.zeros((6, 2), np.float32)[:, 0]  # one axis, strided: written through
    enc.read(exam, 1, out=strided)
    np.testing.assert_array_equal(strided, [0, 0.5, 0.5, 0, 0, 0])  # nothing was consumed
