"""Tensors per filter step (covariance, correlation, attitude) as one Arrow column a chunk.

Tensors cannot go through ``rr.Tensor.columns`` in rerun 0.41 (it treats the stack as one
tensor, and a batch of ``TensorData`` is refused), so :func:`tensor_column` builds the very same
Arrow column that ``rr.Tensor`` produces for one matrix, for all steps at once; per-step
``rec.log`` (:func:`log_tensors_per_step`) is the fallback and was 30 times slower here.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import NDArray

from recordings import TIMELINE
from recordings.series import NANOSECONDS, time_columns

TENSOR_DTYPE = np.float32  #: covariance and correlation: half the bytes of float64, ample to view
#: The member of rerun's tensor-buffer union for each element type (as its serializer names them).
UNION_MEMBERS = {np.float16: "F16", np.float32: "F32", np.float64: "F64"}
TENSOR_CHUNK_STEPS = 512  #: steps per tensor chunk (~2 MB for 33 states), so none is huge
DIM_NAMES = ("state", "state")


class ArrowBatch:
    """A ready Arrow array seen as a component batch (the ``ComponentBatchLike`` protocol)."""

    def __init__(self, array: pa.Array) -> None:
        self.array = array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def _fixed_lists(values: pa.Array, width: int, list_type: pa.DataType) -> pa.Array:
    """``values`` cut into lists of ``width`` items, typed as ``list_type``."""
    offsets = pa.array(np.arange(len(values) // width + 1, dtype=np.int32) * width)
    return pa.ListArray.from_arrays(offsets, values, type=list_type)


def _union_index(union: pa.DenseUnionType, member: str) -> int:
    return [union.field(i).name for i in range(union.num_fields)].index(member)


def _dense_union(union: pa.DenseUnionType, member: str, child: pa.Array) -> pa.Array:
    """A dense union whose every value is the next item of ``child`` under ``member``."""
    index = _union_index(union, member)
    children = [pa.nulls(0, type=union.field(i).type) for i in range(union.num_fields)]
    children[index] = child
    type_ids = pa.array(np.full(len(child), union.type_codes[index], np.int8))
    value_offsets = pa.array(np.arange(len(child), dtype=np.int32))
    return pa.Array.from_buffers(
        type=union,
        length=len(child),
        buffers=[None, type_ids.buffers()[1], value_offsets.buffers()[1]],
        children=children,
    )


def tensor_column(stack: NDArray, dim_names: Sequence[str]) -> rr.ComponentColumn:
    """One ``Tensor:data`` cell per matrix of ``stack`` (S, ...), built for all S at once.

    The Arrow type and the descriptor are taken from what ``rr.Tensor`` makes of the first
    matrix, so the cells are exactly those per-step ``rec.log(path, rr.Tensor(m))`` writes
    (a test compares the two).
    """
    reference = rr.Tensor(stack[0], dim_names=dim_names).as_component_batches()[0]
    cell = reference.as_arrow_array().type
    count, shape = stack.shape[0], stack.shape[1:]
    shapes = pa.array(np.tile(np.asarray(shape, np.uint64), count))
    names = pa.array(list(dim_names) * count, pa.string())
    union = cell.field("buffer").type
    member = UNION_MEMBERS[stack.dtype.type]
    member_type = union.field(_union_index(union, member)).type
    values = _fixed_lists(pa.array(stack.reshape(-1)), math.prod(shape), member_type)
    cells = pa.StructArray.from_arrays(
        [
            _fixed_lists(shapes, len(shape), cell.field("shape").type),
            _fixed_lists(names, len(dim_names), cell.field("names").type),
            _dense_union(union, member, values),
        ],
        fields=list(cell),
    )
    return rr.ComponentColumn(reference.component_descriptor(), ArrowBatch(cells))


def mat3x3_column(mats: NDArray) -> pa.Array:
    """The ``(N, 3, 3)`` matrices ``mats`` as rerun's ``TransformMat3x3`` column, built at once:
    float32, each matrix by columns, as rerun stores one (its own conversion makes a ``Mat3x3``
    of each, about 4 us apiece: 0.046 s of il96's recording; a test compares the two)."""
    cell = rr.components.TransformMat3x3Batch([np.eye(3)]).as_arrow_array().type
    by_columns = np.ascontiguousarray(mats.astype(np.float32).transpose(0, 2, 1))
    return pa.FixedSizeListArray.from_arrays(by_columns.reshape(-1), type=cell)


def send_tensors(
    rec: rr.RecordingStream,
    path: str,
    t: NDArray,
    stack: NDArray,
    convert: Callable[[NDArray], NDArray] = lambda part: part,
) -> None:
    """One ``rr.Tensor`` per step, in slices of :data:`TENSOR_CHUNK_STEPS`; ``convert`` makes
    each slice of ``stack`` what is logged, so that a long flight's whole history is never
    converted at once."""
    for start in range(0, len(t), TENSOR_CHUNK_STEPS):
        part = slice(start, start + TENSOR_CHUNK_STEPS)
        values = convert(stack[part])
        try:
            column = tensor_column(values, DIM_NAMES)
        except (pa.ArrowException, ValueError, KeyError) as exc:
            # A rerun release that changes the tensor layout: same data by the slow path.
            warnings.warn(f"{path}: tensors logged step by step ({exc})", stacklevel=2)
            log_tensors_per_step(rec, path, t[part], values)
            continue
        rec.send_columns(path, indexes=time_columns(t[part]), columns=[column])


def log_tensors_per_step(rec: rr.RecordingStream, path: str, t: NDArray, stack: NDArray) -> None:
    """The reference path: ``rec.log`` each matrix at its own time."""
    for ti, matrix in zip(t, stack, strict=True):
        rec.set_time(TIMELINE, duration=np.timedelta64(round(ti * NANOSECONDS), "ns"))
        rec.log(path, rr.Tensor(matrix, dim_names=DIM_NAMES))
    rec.reset_time()
