"""The action-scoring head's logits and their gradients in one compiled pass (numba).

logit(b, a) = sum_h relu(x[b, a] . W[h] + c[h]) u[b, h] is what
``einsum("bah,bh->ba", relu(Linear(x)), u)`` computes. Torch materialises the (batch,
actions, hidden) embedding, its ReLU and their gradients (42 MB each for a 512-sample
minibatch of office's 1,296 actions): about a third of a PPO update's time went to them. Here
each sample's embedding is built one hidden unit at a time over its actions (a few kB, in
the CPU's first cache), by the forward and again by the backward, and never stored; the
sums run in another order than torch's, so the values agree to float32 rounding
(tests/test_fused_scoring.py compares them with torch's autograd).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch


@functools.cache
def _compiled() -> tuple[Any, Any] | None:
    """(forward, backward) kernels, or None without numba (imported once; each kernel
    compiles, or loads from numba's cache, at its first call)."""
    try:
        from . import _fused_kernels
    except ImportError:  # pragma: no cover  # numba is part of the train extra
        return None
    return _fused_kernels.forward, _fused_kernels.backward


def available() -> bool:
    """Whether the compiled kernels can run (numba installed)."""
    return _compiled() is not None


def _kernels() -> tuple[Any, Any]:
    kernels = _compiled()
    if kernels is None:
        raise RuntimeError("fused action scoring needs numba (pip install 'cosearch[train]')")
    return kernels


def _threads() -> None:
    """numba's threads follow torch's (train() sets those for the updates)."""
    import numba

    threads = torch.get_num_threads()
    most = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    numba.set_num_threads(max(1, min(threads, most)))
    # numba's OpenMP layer, started by its first use, sets the OpenMP runtime's thread count
    # to all cores, and torch shares that runtime: without this, torch's one thread became two
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def _check_shapes(
    rows: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, u: torch.Tensor
) -> None:
    # the kernels index without bounds checks: a mismatch must not reach them
    if rows.dim() != 3:
        raise ValueError(f"rows must be (batch, actions, features), got shape {tuple(rows.shape)}")
    n_b, _, n_f = rows.shape
    if weight.dim() != 2 or weight.shape[1] != n_f or weight.shape[0] < 1:
        raise ValueError(f"weight must be (hidden, {n_f}), got shape {tuple(weight.shape)}")
    n_h = weight.shape[0]
    for name, t, want in (("bias", bias, (n_h,)), ("u", u, (n_b, n_h))):
        if tuple(t.shape) != want:
            raise ValueError(f"{name} must have shape {want}, got {tuple(t.shape)}")


class FusedScores(torch.autograd.Function):
    """logits = sum_h relu(rows @ weight.T + bias)[..., h] * u[:, h]; rows (B, A, F) float32
    carry no gradient; weight (H, F), bias (H,), u (B, H) do."""

    @staticmethod
    def forward(
        ctx: Any, rows: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, u: torch.Tensor
    ) -> torch.Tensor:
        forward, _ = _kernels()
        _check_shapes(rows, weight, bias, u)
        x = rows.detach()  # any strides: the kernels read them as they are, no copy
        w_t = weight.detach().t().contiguous()
        c = bias.detach().contiguous()
        uu = u.detach().contiguous()
        out = torch.empty(x.shape[:2], dtype=torch.float32)
        _threads()
        forward(x.numpy(), w_t.numpy(), c.numpy(), uu.numpy(), out.numpy())
        ctx.save_for_backward(x, w_t, c, uu)
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        _, backward = _kernels()
        x, w_t, c, u = ctx.saved_tensors
        n_b, _, n_f = x.shape
        n_h = c.shape[0]
        g = grad.contiguous().to(torch.float32)
        grad_u = np.empty((n_b, n_h), dtype=np.float32)
        grad_c = np.empty((n_b, n_h), dtype=np.float32)
        grad_w = np.empty((n_b, n_f, n_h), dtype=np.float32)
        _threads()
        backward(x.numpy(), w_t.numpy(), c.numpy(), u.numpy(), g.numpy(), grad_u, grad_w, grad_c)
        return (
            None,
            torch.from_numpy(grad_w.sum(axis=0, dtype=np.float64).T.astype(np.float32)),
            torch.from_numpy(grad_c.sum(axis=0, dtype=np.float64).astype(np.float32)),
            torch.from_numpy(grad_u),
        )


def applies(rows: torch.Tensor, weight: torch.Tensor, u: torch.Tensor) -> bool:
    """Whether :func:`fused_scores` takes these: float32 CPU tensors, numba installed (the
    head falls back to torch's ops otherwise)."""
    tensors = (rows, weight, u)
    return all(t.dtype == torch.float32 and t.device.type == "cpu" for t in tensors) and (
        available()
    )


def fused_scores(
    rows: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, u: torch.Tensor
) -> torch.Tensor:
    """(B, A) logits of :class:`FusedScores`."""
    return FusedScores.apply(rows, weight, bias, u)
