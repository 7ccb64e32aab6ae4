"""The matrix form of the lane kernels: C from the algorithm of a CasADi MX Function, matrix
operations kept whole, across L lanes.

The matrix form of ``emit``: where the SX algorithm has one instruction per
scalar (so a product W x of an n x n matrix is n^2 of them, and the C grows
with n^2), the MX algorithm has one per matrix operation, and each becomes a
loop: the C stays the same size at every n.  CasADi still gives the
derivatives (the MX Function is a value and its reverse-mode derivative);
this package only translates its instructions:

- elementwise operations (``ops.OPS``, a scalar operand broadcast) -> one
  loop over the nonzeros and the lanes;
- ``mtimes`` (z + x y) -> dense loops (j, r, i, lane; the sum over r in
  order, so a net's result does not depend on its lane or on L), or a table
  of products for sparse operands;
- every operation that only moves nonzeros (slices, concatenations,
  reshapes, transposes, projections, splits, assignments into nonzeros) ->
  copies, the map from input to output nonzeros read off CasADi itself
  (``moves``): runs of consecutive elements
  as loops, a dense transpose as a double loop, anything else as a table;
- ``dot`` -> a sum over nonzeros in order.

A value is a lane array (element q of lane l at ``[q*L + l]``), a uniform
array (the same in every lane: functions of t, dt and w only) or one
constant.  Work slots live in the caller's scratch ``ws`` (``Layout``); a
forward value the reverse part reads is stored on the tape, as in ``emit``.
Operations without a form here (calls of other Functions, solves, norms)
raise ``unsupported``: the kernel then uses the scalar form.
"""
from __future__ import annotations

from .emit import emit_split

__all__ = ["emit_split"]
