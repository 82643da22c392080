"""Batched products used by the network's modules (episodes along the first axis)."""

from __future__ import annotations

import torch
from torch import Tensor


# Batched products use torch.bmm: with one intra-op thread per process (what the loop and
# the benchmarks use) it is as fast as a broadcast multiply-and-sum at B = 1 and 3-4x faster
# at B >= 1024. (With several threads on a busy 2-core machine, bmm of these tiny matrices
# can stall on thread start-up; the loop and the benchmarks run single-threaded.)
def _norm(x: Tensor) -> Tensor:
    """Row norms of (B, k) (``Tensor.norm`` goes through a slower Python wrapper)."""
    return torch.linalg.vector_norm(x, dim=1)


def _bvec(A: Tensor, x: Tensor) -> Tensor:
    """Batched matrix-vector product ``A x``: A (B, p, q), x (B, q) -> (B, p)."""
    return torch.bmm(A, x[:, :, None])[:, :, 0]


def _bvecT(x: Tensor, A: Tensor) -> Tensor:
    """Batched row-vector-matrix product ``x^T A``: x (B, p), A (B, p, q) -> (B, q)."""
    return torch.bmm(x[:, None, :], A)[:, 0, :]
