"""A forward map of a small Function over K columns, called through ctypes: ``fn.map(K)`` without the
hundred microseconds of CasADi's Python call.

``ForwardMap(fn, K)(*args)`` returns what ``[np.asarray(r) for r in fn.map(K)(*args)]`` does: every input
an array (rows, K), every output (rows, K), zeros where a sparse output has no nonzero.  The C is
CasADi's own code of ``fn`` (``CodeGenerator``) and a driver that gathers each column from the caller's
arrays, calls it and scatters the results; compiled with the lane kernels' flags (``build.FLAGS``: no
fused multiply-adds, so every operation is the one IEEE operation CasADi's virtual machine performs, and
libm's functions), a column equals CasADi's own evaluation bit for bit.  gcc compiles it in about a
second (an emitted lane form of the same 4000 instructions takes 20 s and more), and the columns of
chapter 6 (one per agent) are too few for lanes to pay.
"""
from __future__ import annotations

import ctypes
import os
import tempfile
import threading
from pathlib import Path

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError

from .build import load


class ForwardMap:
    """``fn`` over K columns (see the module doc); a SolverError where CasADi cannot write ``fn`` as C."""

    def __init__(self, fn: ca.Function, K: int):
        self.fn, self.K = fn, K
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        for i in range(self.n_in):
            if fn.size2_in(i) != 1 or not fn.sparsity_in(i).is_dense():
                raise SolverError(f"a forward map takes dense column inputs; {fn.name()} input {i} is not one")
        for i in range(self.n_out):
            if fn.size2_out(i) != 1:
                raise SolverError(f"a forward map gives column outputs; {fn.name()} output {i} is not one")
        self.rows_in = [fn.size1_in(i) for i in range(self.n_in)]
        self.rows_out = [fn.size1_out(i) for i in range(self.n_out)]
        self.lib = load(self.source(), "forward")
        self.lib.mb_forward_run.argtypes = [ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p]
        self.lib.mb_forward_run.restype = ctypes.c_int
        self._lock = threading.Lock()

    def source(self) -> str:
        fn = self.fn
        name = "mb_fwd_" + "".join(c if c.isalnum() else "_" for c in fn.name())
        with tempfile.TemporaryDirectory() as tmp:
            gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            try:
                gen.add(_renamed(fn, name))
                gen.generate(tmp + os.sep)
            except RuntimeError as e:
                raise SolverError(f"CasADi cannot write {fn.name()} as C: {e}") from None
            code = (Path(tmp) / f"{name}.c").read_text()
        if "#error" in code:
            raise SolverError(f"CasADi cannot write {fn.name()} as C")
        rows = []
        for i in range(self.n_out):
            rows.append("{" + ", ".join(str(r) for r in fn.sparsity_out(i).row()) + "}" if fn.nnz_out(i) else "{0}")
        tables = "\n".join(f"static const long mb_rows{i}[] = {r};" for i, r in enumerate(rows))
        n_in, n_out = self.n_in, self.n_out
        gather = "\n".join(f"        for (long i = 0; i < {r}; ++i) in{k}[i] = ((const double *)args[{k}])[i * K + c];"
                           for k, r in enumerate(self.rows_in))
        scatter = "\n".join(
            f"        for (long i = 0; i < {self.rows_out[k]}; ++i) ((double *)res[{k}])[i * K + c] = 0.0;\n"
            f"        for (long i = 0; i < {fn.nnz_out(k)}; ++i) ((double *)res[{k}])[mb_rows{k}[i] * K + c] = out{k}[i];"
            for k in range(n_out))
        decl = "\n".join([f"    double in{k}[{max(r, 1)}];" for k, r in enumerate(self.rows_in)] +
                         [f"    double out{k}[{max(fn.nnz_out(k), 1)}];" for k in range(n_out)])
        return code + f"""
{tables}
/* K columns: args[k] (rows, K), res[k] (rows, K), each column through {name} */
int mb_forward_run(long K, void **args, void **res) {{
{decl}
    const double *arg[{max(fn.sz_arg(), 1)}] = {{{", ".join(f"in{k}" for k in range(n_in)) or "0"}}};
    double *out[{max(fn.sz_res(), 1)}] = {{{", ".join(f"out{k}" for k in range(n_out)) or "0"}}};
    long long iw[{max(fn.sz_iw(), 1)}];
    double w[{max(fn.sz_w(), 1)}];
    for (long c = 0; c < K; ++c) {{
{gather}
        if ({name}(arg, out, iw, w, 0)) return 1;
{scatter}
    }}
    return 0;
}}
"""

    def __call__(self, *args) -> list[np.ndarray]:
        K = self.K
        if len(args) != self.n_in:
            raise SolverError(f"{self.fn.name()}: expected {self.n_in} inputs, found {len(args)}")
        ins = []
        for i, a in enumerate(args):
            a = np.ascontiguousarray(a, dtype=float)
            if a.size != self.rows_in[i] * K:
                raise SolverError(f"{self.fn.name()} input {i}: expected ({self.rows_in[i]}, {K}), found {a.shape}")
            ins.append(a)
        outs = [np.empty((r, K)) for r in self.rows_out]
        argv = (ctypes.c_void_p * max(self.n_in, 1))(*[a.ctypes.data for a in ins])
        resv = (ctypes.c_void_p * max(self.n_out, 1))(*[o.ctypes.data for o in outs])
        with self._lock:
            if self.lib.mb_forward_run(K, argv, resv):
                raise SolverError(f"{self.fn.name()}: the compiled evaluation failed")
        return outs


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under the C name ``name`` (its own expressions again: the same operations), so that its symbol
    cannot meet another library's."""
    args = fn.sx_in() if fn.is_a("SXFunction") else fn.mx_in()
    return ca.Function(name, args, fn.call(args))
