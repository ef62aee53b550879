"""agents.fused_scoring: the compiled action-scoring logits and gradients against torch's
autograd of the same formula."""

import os
import subprocess
import sys

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("numba")

from cosearch.agents import fused_scoring  # noqa: E402
from cosearch.agents.networks import ActionScoringHead, ScoringFeatures  # noqa: E402


def reference(rows, weight, bias, u):
    """The head's formula in torch's ops: einsum("bah,bh->ba", relu(rows W^T + c), u)."""
    return torch.einsum("bah,bh->ba", torch.relu(rows @ weight.T + bias), u)


def inputs(seed, batch=5, actions=37, features=8, hidden=16):
    g = torch.Generator().manual_seed(seed)
    # a strided view: the kernels read any layout
    wide = torch.rand(batch, actions, features + 3, generator=g)
    rows = wide[:, :, 1 : features + 1]
    weight = torch.randn(hidden, features, generator=g, requires_grad=True)
    bias = torch.randn(hidden, generator=g, requires_grad=True)
    u = torch.randn(batch, hidden, generator=g, requires_grad=True)
    # a loss gradient with zeros, as masked actions give
    grad = torch.randn(batch, actions, generator=g) * (
        torch.rand(batch, actions, generator=g) > 0.3
    )
    return rows, weight, bias, u, grad


@pytest.mark.parametrize("seed", range(4))
def test_logits_and_gradients_equal_autograd_to_float32_rounding(seed):
    rows, weight, bias, u, grad = inputs(seed)
    assert not rows.is_contiguous()
    params = (weight, bias, u)
    ref = reference(rows, *params)
    ref_grads = torch.autograd.grad(ref, params, grad)
    out = fused_scoring.fused_scores(rows, *params)
    out_grads = torch.autograd.grad(out, params, grad)
    # some units are off for some actions: the ReLU's gradient is exercised both ways
    pre = rows @ weight.T + bias
    assert (pre > 0).any() and (pre <= 0).any()
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)
    for got, want in zip(out_grads, ref_grads, strict=True):
        scale = float(want.abs().max())
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6 * scale)


def test_a_hand_computed_case():
    # two hidden units: z = (1*2 + 1, 1*(-1) + 0) = (3, -1); logit = 3 * 0.5 + 0 = 1.5
    rows = torch.tensor([[[1.0]]])
    weight = torch.tensor([[2.0], [-1.0]], requires_grad=True)
    bias = torch.tensor([1.0, 0.0], requires_grad=True)
    u = torch.tensor([[0.5, 4.0]], requires_grad=True)
    out = fused_scoring.fused_scores(rows, weight, bias, u)
    assert out.item() == 1.5
    out.backward()
    # d/du = relu(z) = (3, 0); d/dW[0] = u0 * x = 0.5; unit 1 is off: no gradient
    assert u.grad.tolist() == [[3.0, 0.0]]
    assert weight.grad.tolist() == [[0.5], [0.0]]
    assert bias.grad.tolist() == [0.5, 0.0]


def test_results_do_not_depend_on_the_thread_count():
    # each sample is one thread's work and the batch sums run after, in one order
    import numba

    rows, weight, bias, u, grad = inputs(7, batch=16)
    runs, before = [], torch.get_num_threads()
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        torch.set_num_threads(threads)
        try:
            out = fused_scoring.fused_scores(rows, weight, bias, u)
            runs.append((out, *torch.autograd.grad(out, (weight, bias, u), grad)))
        finally:
            torch.set_num_threads(before)
    for a, b in zip(*runs, strict=True):
        assert torch.equal(a, b)


def test_nan_in_the_rows_reaches_the_logits():
    # torch's ReLU keeps NaN; a ReLU written z if z > 0 else 0 would make the logit finite
    rows, weight, bias, u, _ = inputs(1)
    rows = rows.clone()
    rows[2, 5, 0] = float("nan")
    out = fused_scoring.fused_scores(rows, weight, bias, u)
    assert torch.isnan(out[2, 5]) and torch.isfinite(out[2, :5]).all()


def test_the_head_scores_updates_fused_and_rollouts_with_torch(monkeypatch):
    head = ActionScoringHead(6, (37, 8))
    rows, *_ = inputs(3, batch=4)
    features = ScoringFeatures(torch.randn(4, 6), rows)
    calls = []
    real = fused_scoring.fused_scores
    monkeypatch.setattr(fused_scoring, "fused_scores", lambda *a: calls.append(1) or real(*a))
    with torch.no_grad():  # a rollout or an evaluation: torch's ops, unchanged
        inference = head.forward_actor(features)
    assert not calls
    update = head.forward_actor(features)
    assert calls
    torch.testing.assert_close(update, inference, rtol=1e-5, atol=1e-6)
    head.fused = False
    calls.clear()
    head.forward_actor(features)
    assert not calls
    # float64 (a policy moved to double) falls back to torch's ops
    head.fused = True
    head.double()
    head.forward_actor(ScoringFeatures(*(t.double() for t in features)))
    assert not calls


def test_a_fresh_compile_and_numba_cache_give_the_same_bits_on_torchs_threads(tmp_path):
    # LLVM may vectorise the sums differently where a kernel calls another compiled
    # function; every helper is inlined, so the first (compiling) run and a cached one agree
    script = (
        "import hashlib, torch\n"
        "torch.set_num_threads(1)\n"
        "from cosearch.agents.fused_scoring import fused_scores\n"
        "g = torch.Generator().manual_seed(0)\n"
        "rows = torch.rand(8, 300, 10, generator=g)[:, :, 1:9]\n"
        "shapes = ((16, 8), (16,), (8, 16))\n"
        "p = [torch.randn(*s, generator=g, requires_grad=True) for s in shapes]\n"
        "out = fused_scores(rows, *p)\n"
        "h = hashlib.sha256(out.detach().numpy().tobytes())\n"
        "for t in torch.autograd.grad(out, p, torch.randn(8, 300, generator=g)):\n"
        "    h.update(t.numpy().tobytes())\n"
        "print(h.hexdigest(), torch.get_num_threads())\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = [
        subprocess.run(
            [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    assert any(tmp_path.rglob("*.nbi"))  # the second run read what the first compiled
    assert runs[0] == runs[1]
    # numba's OpenMP layer starting in the process left torch's thread count alone
    assert runs[0].split()[1] == "1"


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda r, w, c, u: (r[0], w, c, u), r"rows must be \(batch, actions, features\)"),
        (
            lambda r, w, c, u: (r, w[:, :7], c, u),
            r"weight must be \(hidden, 8\), got shape \(16, 7\)",
        ),
        (lambda r, w, c, u: (r, w, c[:15], u), r"bias must have shape \(16,\), got \(15,\)"),
        (lambda r, w, c, u: (r, w, c, u[:4]), r"u must have shape \(5, 16\)"),
    ],
)
def test_mismatched_shapes_are_refused_before_the_kernels(change, message):
    rows, weight, bias, u, _ = inputs(0)
    with pytest.raises(ValueError, match=message):
        fused_scoring.fused_scores(*change(rows, weight, bias, u))
