"""Batches from loader workers in one shared-memory buffer.

A DataLoader worker hands every tensor of its batch to the training process through a shared-memory
file and file descriptor of its own, which for a batch of a dozen or more tensors costs more than the
batch itself (a collated PyG batch of 4 FluidFall graphs: 9 ms to build, 25 ms to arrive from a
worker). Packed, its tensors travel as one buffer and arrive as views into it, with the same values,
dtypes and shapes.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Callable, Iterator
from typing import Any

import torch
from torch.utils.data import DataLoader, get_worker_info

ALIGN = 64  # bytes: each tensor starts on a cache line, so a view of any dtype is aligned


class _TensorsApart(pickle.Pickler):
    """Pickles an object with its tensors left out (replaced by their place in `tensors`)."""

    def __init__(self, file, tensors: list[torch.Tensor]):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.tensors = tensors

    def persistent_id(self, obj: Any) -> int | None:
        if not isinstance(obj, torch.Tensor):
            return None
        self.tensors.append(obj)
        return len(self.tensors) - 1


class _TensorsFrom(pickle.Unpickler):
    def __init__(self, file, tensors: list[torch.Tensor]):
        super().__init__(file)
        self.tensors = tensors

    def persistent_load(self, pid: int) -> torch.Tensor:
        return self.tensors[pid]


class PackedBatch:
    """An object (a batch) whose tensors are copied into one byte buffer; the rest is pickled apart.

    Shapes: buffer (bytes,) uint8; layout: per tensor (dtype, shape, byte offset).
    """

    def __init__(self, batch: Any):
        tensors: list[torch.Tensor] = []
        skeleton = io.BytesIO()
        _TensorsApart(skeleton, tensors).dump(batch)
        self.skeleton = skeleton.getvalue()
        self.layout, end = [], 0
        for tensor in tensors:
            if tensor.requires_grad:
                raise ValueError("PackedBatch: a tensor requires grad; loader batches hold data only")
            self.layout.append((tensor.dtype, tuple(tensor.shape), end))
            end += -(-tensor.nbytes // ALIGN) * ALIGN  # rounded up to the next aligned start
        self.buffer = torch.empty(end, dtype=torch.uint8)
        for tensor, part in zip(tensors, self._parts()):
            part.copy_(tensor.reshape(-1))

    def _parts(self) -> list[torch.Tensor]:
        """Views of the buffer, one per tensor, in its dtype and (flat) length."""
        parts = []
        for dtype, shape, offset in self.layout:
            nbytes = torch.Size(shape).numel() * dtype.itemsize
            parts.append(self.buffer[offset : offset + nbytes].view(dtype))
        return parts

    def unpack(self) -> Any:
        tensors = [part.view(shape) for part, (_, shape, _) in zip(self._parts(), self.layout)]
        return _TensorsFrom(io.BytesIO(self.skeleton), tensors).load()


class PackInWorkers:
    """A collate function whose batches, where made in a loader worker, travel as PackedBatch."""

    def __init__(self, collate: Callable[[list], Any]):
        self.collate = collate

    def __call__(self, items: list) -> Any:
        batch = self.collate(items)
        return batch if get_worker_info() is None else PackedBatch(batch)


class UnpackingDataLoader(DataLoader):
    """A DataLoader that unpacks the PackedBatch its workers send, so it yields the batches themselves."""

    def __iter__(self) -> Iterator[Any]:
        for batch in super().__iter__():
            yield batch.unpack() if isinstance(batch, PackedBatch) else batch
