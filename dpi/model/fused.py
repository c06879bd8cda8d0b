"""Fused CPU kernels: the same numbers as the plain torch operations in fewer memory passes.

Between DPI-Net's matrix products, time goes into memory-bound passes over per-relation tensors (bias
copies, ReLUs, gathers, adds, the scatter sum). Two kernels remove most of them when no gradient is
needed (rollouts, evaluation, control's random shooting), and the second in training too:

- `linear`: oneDNN's linear with the bias and ReLU applied in the matrix product's epilogue
  (`torch.ops.mkldnn._linear_pointwise`, the op inductor emits on CPU); on few float32 rows torch's
  own product and an in-place ReLU, which run faster there;
- `effect_sums`: per receiver, the sum of relu(relation term + receiver term + sender term) over its
  relations in one pass (numba, blocks of receivers in parallel over the torch thread count;
  relations sorted by receiver, so no two threads write one row), with its backward in one pass too
  (training uses it).

`usable(x)` says when the linear applies (CPU, float32, or bf16 where oneDNN has bf16 products; no
gradient), `effect_sums_usable` when the effect sums do (CPU, float32 or float64); otherwise callers
use the plain operations. With a gradient, `trainable_usable(x)` says when `TrainableLinear` (the
same call as `linear`, with a backward of its own) applies: CPU, float32, no autocast.

oneDNN compiles a product per shape, a few ms each: row counts that change every call (a batch's
relations) make it slower than torch's own product. Callers give it rows padded to a multiple of
`ROW_BLOCK`, so a run meets a few dozen shapes, each compiled once.
"""

from __future__ import annotations

import os
import threading

import numba
import numpy as np
import torch
from numba import njit, prange

# numba's OpenMP layer would reset torch's OpenMP thread count on its first parallel call
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"
MKLDNN_LINEAR = getattr(torch.ops.mkldnn, "_linear_pointwise", None) if torch.backends.mkldnn.is_available() else None
DTYPES = (torch.float32, torch.bfloat16)
# oneDNN's bf16 products need AVX-512 BF16 or AMX; without them (an AVX2 CPU) bf16 takes torch's own kernels
BF16 = MKLDNN_LINEAR is not None and getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: False)()


def usable(x: torch.Tensor) -> bool:
    """Whether the fused kernels may replace the plain operations for this input."""
    if MKLDNN_LINEAR is None or x.device.type != "cpu" or x.dtype not in DTYPES or torch.is_grad_enabled():
        return False
    autocast_bf16 = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
    return BF16 or not (x.dtype == torch.bfloat16 or autocast_bf16)


# up to this many rows a float32 product is faster as torch's own (MKL) with the ReLU in place than as
# oneDNN's fused call: 1.16-1.24x at 817 rows, equal at 2048, oneDNN 1.4x at 21 thousand (AMD EPYC, 1 thread)
TORCH_ROWS = 2048


def linear(
    x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, relu: bool, out: torch.Tensor | None = None
) -> torch.Tensor:
    """x W^T + b, then ReLU where `relu`: one oneDNN call, or torch's product and an in-place ReLU on few
    float32 rows (`TORCH_ROWS`). `out`: a float32 tensor to write the result into (and return).
    Shapes: x (m, in), weight (out, in) -> (m, out)."""
    if torch.is_autocast_enabled("cpu"):  # autocast does not reach this op: cast as it would
        x = x.to(torch.get_autocast_dtype("cpu"))
    if weight.dtype != x.dtype:  # under bf16 autocast the input is cast, the parameters follow it
        weight, bias = weight.to(x.dtype), None if bias is None else bias.to(x.dtype)
    if x.dtype == torch.float32 and len(x) <= TORCH_ROWS:
        if bias is None:
            result = torch.mm(x, weight.T, out=out)
        else:
            result = torch.addmm(bias, x, weight.T, out=out)
        return result.relu_() if relu else result
    result = MKLDNN_LINEAR(x, weight.contiguous(), bias, "relu" if relu else "none", [], "")
    return result if out is None else out.copy_(result)


def has_onednn() -> bool:
    """Whether this torch has oneDNN's fused linear (`onednn_linear`)."""
    return MKLDNN_LINEAR is not None


def onednn_linear(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """x W^T by oneDNN's linear alone (no bias, no ReLU), as the fast path calls it above `TORCH_ROWS`
    rows, where `has_onednn()`. For timing products against torch's own (the step floor).
    Shapes: x (m, in), weight (out, in) -> (m, out)."""
    return MKLDNN_LINEAR(x, weight.contiguous(), None, "none", [], "")


ROW_BLOCK = 256


def trainable_usable(x: torch.Tensor) -> bool:
    """Whether `TrainableLinear` may replace the plain Linear (and ReLU) for this input."""
    return (
        MKLDNN_LINEAR is not None
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and torch.is_grad_enabled()
        and not torch.is_autocast_enabled("cpu")
    )


class TrainableLinear(torch.autograd.Function):
    """relu(x W^T + b) (or without the ReLU) by `linear` (one oneDNN call above `TORCH_ROWS` rows);
    backward: the ReLU's mask from the output, the input's gradient by `linear` too, the weight's by
    torch.mm (a long inner dimension, which oneDNN's linear would need transposed copies for).

    Shapes: x (m, in), weight (out, in), bias (out,) -> (m, out).
    """

    @staticmethod
    def forward(ctx, x, weight, bias, relu):
        out = linear(x, weight, bias, relu)
        ctx.relu = relu
        ctx.save_for_backward(x, weight, out if relu else None)
        return out

    @staticmethod
    def backward(ctx, grad):
        x, weight, out = ctx.saved_tensors
        grad = grad.contiguous()
        if ctx.relu:
            grad = torch.ops.aten.threshold_backward(grad, out, 0)
        needs_x, needs_weight, needs_bias, _ = ctx.needs_input_grad
        grad_x = linear(grad, weight.t(), None, relu=False) if needs_x else None
        grad_weight = grad.t().mm(x) if needs_weight else None
        grad_bias = grad.sum(0) if needs_bias else None
        return grad_x, grad_weight, grad_bias, None


# (weight, bias, relu after it): one layer of a chain of products
Layer = tuple[torch.Tensor, "torch.Tensor | None", bool]
WAYS = ("fused", "trainable", "plain")


def way_for(x: torch.Tensor, fuse: bool = True) -> str:
    """How a chain of products runs on `x`: `fused` (`linear`) where that applies, else `plain`."""
    return "fused" if fuse and usable(x) else "plain"


def linear_chain(x: torch.Tensor, layers: list[Layer], way: str, out: torch.Tensor | None = None) -> torch.Tensor:
    """x through each layer's x W^T + b (and ReLU where asked): one `linear` call per layer (`fused`),
    one `TrainableLinear` (`trainable`, with a gradient), or torch's own linear and ReLU (`plain`, the
    numbers of nn.Linear and nn.ReLU). `out`: where the fused chain writes its last layer.
    Shapes: x (m, in) -> (m, out of the last layer)."""
    if way not in WAYS:
        raise ValueError(f"linear_chain: way: expected one of {', '.join(WAYS)}, got {way!r}")
    for k, (weight, bias, relu) in enumerate(layers):
        if way == "fused":
            x = linear(x, weight, bias, relu, out=out if k == len(layers) - 1 else None)
        elif way == "trainable":
            x = TrainableLinear.apply(x, weight, bias, relu)
        else:
            x = torch.nn.functional.linear(x, weight, bias)
            x = torch.relu(x) if relu else x
    return x


EFFECT_BLOCK = 64  # receivers per parallel task


def _effect_sums(relation_term, receiver_term, sender_term, start, sender, out):
    receivers = receiver_term.shape[0]
    for block in prange((receivers + EFFECT_BLOCK - 1) // EFFECT_BLOCK):
        # a receiver's sum in a row of its own, which LLVM keeps apart from the inputs (out's row, which
        # might alias them, was loaded and stored again per relation: 1.6x slower at one thread)
        total = np.empty(out.shape[1], dtype=out.dtype)
        for r in range(block * EFFECT_BLOCK, min(receivers, (block + 1) * EFFECT_BLOCK)):
            total[:] = 0.0
            receiver_row = receiver_term[r]
            for e in range(start[r], start[r + 1]):
                relation_row, sender_row = relation_term[e], sender_term[sender[e]]
                for f in range(total.shape[0]):
                    total[f] += max(relation_row[f] + receiver_row[f] + sender_row[f], 0.0)
            out[r] = total


# one compiled kernel per way of running: numba's thread launch costs about 0.5 ms per call
_EFFECT_SUMS = {"serial": njit(fastmath=True, cache=True)(_effect_sums)}
_EFFECT_SUMS["parallel"] = njit(parallel=True, fastmath=True, cache=True)(_effect_sums)
_NUMBA_THREADS: dict[int, int] = {}  # numba's thread count per calling thread, as last set here


@njit(fastmath=True, cache=True)
def _effect_sums_backward(relation_term, receiver_term, sender_term, start, sender, grad, grads):
    # one thread: relations of different receivers share senders, whose gradient rows they add to
    grad_relation, grad_receiver, grad_sender = grads
    for r in range(receiver_term.shape[0]):
        for e in range(start[r], start[r + 1]):
            s = sender[e]
            for f in range(grad.shape[1]):
                g = grad[r, f] if relation_term[e, f] + receiver_term[r, f] + sender_term[s, f] > 0.0 else 0.0
                grad_relation[e, f] = g
                grad_receiver[r, f] += g
                grad_sender[s, f] += g


class EffectSums(torch.autograd.Function):
    """sum_j relu(relation_term_ij + receiver_term_i + sender_term_j) per receiver i, forward and
    backward in one pass each (the ReLU's mask recomputed in the backward instead of stored).

    Relations are sorted by receiver: receiver r's are start[r]:start[r + 1].
    Shapes: relation_term (E, F), receiver_term (R, F), sender_term (S, F), start (R + 1,), sender (E,)
    -> (R, F); float32 or float64, one dtype.
    """

    @staticmethod
    def forward(ctx, relation_term, receiver_term, sender_term, start, sender):
        terms = [t.detach().contiguous() for t in (relation_term, receiver_term, sender_term)]
        ctx.save_for_backward(*terms, start, sender)
        out = torch.empty_like(terms[1])
        threads = min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS)
        if threads > 1 and _NUMBA_THREADS.get(threading.get_ident()) != threads:  # asking numba costs 0.2 ms
            numba.set_num_threads(threads)
            _NUMBA_THREADS[threading.get_ident()] = threads
        kernel = _EFFECT_SUMS["parallel" if threads > 1 else "serial"]
        kernel(*(t.numpy() for t in terms), start.numpy(), sender.numpy(), out.numpy())
        return out

    @staticmethod
    def backward(ctx, grad):
        relation_term, receiver_term, sender_term, start, sender = ctx.saved_tensors
        grads = tuple(torch.zeros_like(t) for t in (relation_term, receiver_term, sender_term))
        arrays = (relation_term, receiver_term, sender_term, start, sender, grad.contiguous())
        _effect_sums_backward(*(t.numpy() for t in arrays), tuple(g.numpy() for g in grads))
        return (*grads, None, None)


def effect_sums_usable(relation_term: torch.Tensor) -> bool:
    return relation_term.device.type == "cpu" and relation_term.dtype in (torch.float32, torch.float64)


def effect_sums(
    relation_term: torch.Tensor,
    receiver_term: torch.Tensor,
    sender_term: torch.Tensor,
    start: torch.Tensor,
    sender: torch.Tensor,
) -> torch.Tensor:
    """EffectSums with the three terms in one dtype (bf16 ones as float32)."""
    dtype = torch.float64 if relation_term.dtype == torch.float64 else torch.float32
    terms = [t.to(dtype) for t in (relation_term, receiver_term, sender_term)]
    return EffectSums.apply(*terms, start, sender)
