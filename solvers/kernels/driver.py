"""The C driver around the emitted pieces: forward sweep, reverse sweep, checkpoints, threads.

One lane block is L nets side by side.  Per block, the forward sweep runs
``step`` over the horizon and accumulates the error (``err`` where w_k != 0),
keeping the states the reverse sweep needs: every state, or with
checkpoints every c-th one (a segment of c steps is recomputed forward, by
the same compiled ``step``, when the reverse sweep reaches it, so the
gradient is the same to the last bit).  The reverse sweep runs ``rerr`` and
``rstep`` backwards, accumulating dE/dp per lane and leaving dE/dx0.

The horizon ``steps``, ``dt``, the weights ``w`` and the checkpoint
interval are arguments: none of them is compiled in.
"""
from __future__ import annotations

from .machine import isa_c, native_width

#: the parameters every emitted piece takes (unused ones are ignored)
PARAMS = ("const double *restrict x, const double *restrict p, const double *restrict u, double t, double dt, "
          "double w, double *restrict tape, const double *restrict xb, double *restrict y0, double *restrict y1, "
          "double *restrict ws, double *restrict rb, long rs")

#: sums of outer products into the gradient kept over steps before they are added (``matrix``'s deferred
#: ones): about this many terms per flush (RK4: 4 per step, so every 8th step; Euler: every 32nd)
RANK_TERMS = 32


def driver(nx: int, nu: int, np_: int, nw: int, lanes: int, tapes: tuple[int, int], library: str, pieces: str,
           scratch: int = 0, rank: tuple[int, int, str] | None = None) -> str:
    """The C text: ``library``, sizes, the emitted ``pieces`` (mb_step, mb_rstep, mb_err, mb_rerr), the driver;
    ``scratch``: doubles of work space per lane the pieces use (the matrix form's work slots); ``rank``:
    (doubles per lane and step, terms per step, C of ``mb_rflush``) of the step's deferred outer products."""
    rbs, terms, flush = rank or (0, 0, "static void mb_rflush(double *restrict y1, const double *restrict rb, "
                                       "long count) { (void)y1; (void)rb; (void)count; }\n")
    head = (f"#define NX {nx}\n#define NU {max(nu, 1)}\n#define NP {np_}\n#define NW {max(nw, 1)}\n"
            f"#define L {lanes}\n#define NTS {tapes[0]}\n#define NTE {tapes[1]}\n#define NWS ({scratch}L * L)\n"
            f"#define MB_RBS {rbs}L\n#define MB_RB {-(-RANK_TERMS // terms) if terms else 0}L\n"
            f"#define MB_VW {max(2, native_width())}\n")
    return ("#include <pthread.h>\n#include <stdlib.h>\n" + library + head + _RANK + pieces + flush + _DRIVER
            + isa_c("mb_lanes_isa"))


_RANK = r"""
/* G (m x n, column-major, L lanes: element (i, j) of lane l at G[(i + j*m)*L + l]) += the sum over slots
   s < count and terms t < T of x_st y_st' (x_st: m*L doubles at rb + (s*S + ox[t])*L, y_st: n*L at
   rb + (s*S + oy[t])*L), each element's sum in the order (s, t), a product then a sum (no fused multiply-add:
   the tiles and the edges give the same bits); in tiles of MB_JB columns by MB_QB doubles of a column held
   in vector registers (MB_VW doubles each) over the whole sum */
#define MB_QB (L > 2 * MB_VW ? L : 2 * MB_VW)
#define MB_QV (MB_QB / MB_VW)
#define MB_JB 4
typedef double mb_vd __attribute__((vector_size(MB_VW * 8)));
static inline mb_vd mb_vload(const double *p) { mb_vd v; memcpy(&v, p, sizeof v); return v; }
static inline void mb_vstore(double *p, mb_vd v) { memcpy(p, &v, sizeof v); }
/* the factor y (its L lanes) as it multiplies the tile's v-th vector: element e is lane (v*MB_VW + e) % L */
static inline mb_vd mb_yvec(const double *y, int v) {
    if (L >= MB_VW) return mb_vload(y + (v * MB_VW) % L);
    mb_vd r;
    for (int e = 0; e < MB_VW; ++e) r[e] = y[e % L];
    return r;
}
static __attribute__((noinline)) void mb_rank(double *restrict G, const double *restrict rb, long count, long S, int T,
                                              const long *ox, const long *oy, int m, int n) {
    const long M = (long)m * L, R = count * T;
    const double *xp[R], *yp[R];
    for (long s = 0; s < count; ++s)
        for (int t = 0; t < T; ++t) {
            xp[s * T + t] = rb + (s * S + ox[t]) * L;
            yp[s * T + t] = rb + (s * S + oy[t]) * L;
        }
    for (long q0 = 0; q0 < M; q0 += MB_QB)  /* a slab of the x columns stays in L1 while the tiles sweep the y */
        for (int j0 = 0; j0 < n; j0 += MB_JB) {
            if (j0 + MB_JB <= n && q0 + MB_QB <= M) {
                mb_vd c[MB_JB][MB_QV];
                for (int jj = 0; jj < MB_JB; ++jj)
                    for (int v = 0; v < MB_QV; ++v) c[jj][v] = mb_vload(G + (j0 + jj) * M + q0 + v * MB_VW);
                for (long r = 0; r < R; ++r) {
                    const double *x = xp[r] + q0, *y = yp[r] + (long)j0 * L;
                    mb_vd xv[MB_QV];
                    for (int v = 0; v < MB_QV; ++v) xv[v] = mb_vload(x + v * MB_VW);
                    for (int jj = 0; jj < MB_JB; ++jj)
                        for (int v = 0; v < MB_QV; ++v) {
                            mb_vd pr = xv[v] * mb_yvec(y + jj * L, v);
                            c[jj][v] = c[jj][v] + pr;
                        }
                }
                for (int jj = 0; jj < MB_JB; ++jj)
                    for (int v = 0; v < MB_QV; ++v) mb_vstore(G + (j0 + jj) * M + q0 + v * MB_VW, c[jj][v]);
            } else {  /* the edges: the same sums, one element at a time */
                for (int j = j0; j < n && j < j0 + MB_JB; ++j)
                    for (long q = q0; q < M && q < q0 + MB_QB; ++q) {
                        double c = G[j * M + q];
                        for (long r = 0; r < R; ++r) {
                            double pr = xp[r][q] * yp[r][(long)j * L + q % L];
                            c = c + pr;
                        }
                        G[j * M + q] = c;
                    }
            }
        }
}
"""




_DRIVER = r"""
#define NXL ((long)NX * L)
#define NUL ((long)NU * L)
#define TSL ((long)NTS * L)
#define TEL ((long)NTE * L)

static void mb_zero(double *a, long n) { for (long i = 0; i < n; ++i) a[i] = 0.0; }
static void mb_copy(double *restrict a, const double *restrict b, long n) { for (long i = 0; i < n; ++i) a[i] = b[i]; }

/* doubles of work one block needs for `steps` steps with checkpoints every c (c <= 0: every state stored):
   the checkpoints, a segment of states and the tapes of its steps, two adjoints, the scratch, the rank buffer */
long mb_lanes_work(long steps, long c) {
    int stored = c <= 0 || c >= steps;
    long len = stored ? steps : c, nseg = stored ? 0 : (steps + c - 1) / c;
    return nseg * NXL + (len + 1) * NXL + len * (TSL + TEL) + 2 * NXL + NWS + MB_RB * MB_RBS * L;
}

long mb_lanes_info(long *out) {
    out[0] = NX; out[1] = NU; out[2] = NP; out[3] = NW; out[4] = L; out[5] = NTS; out[6] = NTE;
    return 7;
}

struct mb_seg { double *X, *TS, *TE, *WS, *RB; };

/* steps k0..k1-1 from X[0] (state k0), filling X[1..k1-k0] and the tapes; the error into E */
static void mb_forward(long k0, long k1, double dt, const double *w, const double *U, const double *p,
                       struct mb_seg g, double *E) {
    for (long k = k0; k < k1; ++k) {
        double *xk = g.X + (k - k0) * NXL;
        mb_step(xk, p, U + k * NUL, (double)k * dt, dt, 0.0, g.TS + (k - k0) * TSL, NULL, xk + NXL, NULL, g.WS,
                NULL, 0);
        if (w[k] != 0.0)
            mb_err(xk + NXL, p, U + (k + 1) * NUL, (double)(k + 1) * dt, dt, w[k], g.TE + (k - k0) * TEL,
                   NULL, E, NULL, g.WS, NULL, 0);
    }
}

/* steps k1-1 down to k0 of the reverse sweep on a segment; *xb is dE/dx at k1 on entry, at k0 on exit;
   the step's deferred outer products into slot *nr of the rank buffer, added into G when it is full (so after
   the same steps whatever the segments: the same sums) */
static void mb_reverse(long k0, long k1, double dt, const double *w, const double *U, const double *p,
                       struct mb_seg g, double **xb, double **xb2, double *G, long *nr) {
    for (long k = k1 - 1; k >= k0; --k) {
        const double *xk = g.X + (k - k0) * NXL;
        if (w[k] != 0.0)
            mb_rerr(xk + NXL, p, U + (k + 1) * NUL, (double)(k + 1) * dt, dt, w[k], g.TE + (k - k0) * TEL,
                    NULL, *xb, G, g.WS, NULL, 0);
        mb_rstep(xk, p, U + k * NUL, (double)k * dt, dt, 0.0, g.TS + (k - k0) * TSL, *xb, *xb2, G, g.WS, g.RB, *nr);
        if (MB_RB && ++*nr == MB_RB) {
            mb_rflush(G, g.RB, *nr);
            *nr = 0;
        }
        double *s = *xb; *xb = *xb2; *xb2 = s;
    }
}

static void mb_block(long steps, long c, int grad, double dt, const double *w, const double *x0,
                     const double *U, const double *p, double *E, double *G, double *XB, double *work) {
    int stored = c <= 0 || c >= steps;
    long len = stored ? steps : c, nseg = stored ? 1 : (steps + c - 1) / c;
    double *ck = work;
    struct mb_seg g;
    g.X = work + (stored ? 0 : nseg * NXL);
    g.TS = g.X + (len + 1) * NXL;
    g.TE = g.TS + len * TSL;
    double *xb = g.TE + len * TEL, *xb2 = xb + NXL;
    g.WS = xb2 + NXL;
    g.RB = g.WS + NWS;
    mb_zero(E, L);
    mb_copy(g.X, x0, NXL);
    for (long s = 0; s < nseg; ++s) {
        long k0 = s * len, k1 = k0 + len < steps ? k0 + len : steps;
        if (!stored) mb_copy(ck + s * NXL, g.X, NXL);
        mb_forward(k0, k1, dt, w, U, p, g, E);
        if (!stored) mb_copy(g.X, g.X + (k1 - k0) * NXL, NXL);
    }
    if (!grad) return;
    mb_zero(G, (long)NW * L);
    mb_zero(xb, NXL);
    double scratch[L];
    long nr = 0;
    for (long s = nseg - 1; s >= 0; --s) {
        long k0 = s * len, k1 = k0 + len < steps ? k0 + len : steps;
        if (!stored) {  /* the segment again, by the same compiled step: the same states and tapes */
            mb_copy(g.X, ck + s * NXL, NXL);
            mb_forward(k0, k1, dt, w, U, p, g, scratch);
        }
        mb_reverse(k0, k1, dt, w, U, p, g, &xb, &xb2, G, &nr);
    }
    if (nr) mb_rflush(G, g.RB, nr);
    mb_copy(XB, xb, NXL);
}

/* blocks b0..b1-1: X0 (NX, L), U (steps+1, NU, L), P (NP, L), E (L), G (NW, L), XB (NX, L) per block */
int mb_lanes_run(long b0, long b1, long steps, long c, int grad, double dt, const double *w, const double *X0,
                 const double *U, const double *P, double *E, double *G, double *XB, double *work) {
    for (long b = b0; b < b1; ++b)
        mb_block(steps, c, grad, dt, w, X0 + b * NXL, U + b * (steps + 1) * NUL, P + b * (long)NP * L,
                 E + b * L, G + b * (long)NW * L, XB + b * NXL, work);
    return 0;
}

struct mb_job { long b0, b1, steps, c; int grad; double dt; const double *w, *X0, *U, *P; double *E, *G, *XB, *work; };

static void *mb_thread(void *arg) {
    struct mb_job *j = arg;
    mb_lanes_run(j->b0, j->b1, j->steps, j->c, j->grad, j->dt, j->w, j->X0, j->U, j->P, j->E, j->G, j->XB, j->work);
    return NULL;
}

/* the blocks split over `threads` POSIX threads, each with its own `stride` doubles of work */
int mb_lanes_run_threads(int threads, long nblocks, long steps, long c, int grad, double dt, const double *w,
                         const double *X0, const double *U, const double *P, double *E, double *G, double *XB,
                         double *work, long stride) {
    pthread_t tid[64];
    struct mb_job job[64];
    if (nblocks <= 0) return 0;
    if (threads < 1) threads = 1;
    if (threads > 64) threads = 64;
    if (threads > nblocks) threads = (int)nblocks;
    long b = 0;
    for (int i = 0; i < threads; ++i) {  /* as machine.split: the first threads take one more block */
        long n = nblocks / threads + (i < nblocks % threads);
        job[i] = (struct mb_job){b, b + n, steps, c, grad, dt, w, X0, U, P, E, G, XB, work + i * stride};
        b += n;
    }
    int started = 0;
    for (int i = 1; i < threads; ++i)
        if (pthread_create(&tid[i], NULL, mb_thread, &job[i]) == 0) started = i; else break;
    for (int i = started + 1; i < threads; ++i) mb_thread(&job[i]);  /* threads that could not start: here */
    mb_thread(&job[0]);
    for (int i = 1; i <= started; ++i) pthread_join(tid[i], NULL);
    return 0;
}

/* the library's functions over n values (n a multiple of L), for the accuracy tests */
void mb_lanes_math(int op, long n, const double *restrict x, double *restrict y) {
    for (long i = 0; i + L <= n; i += L) {
        const double *a = x + i;
        double *r = y + i;
        switch (op) {
        case 0: for (int l = 0; l < L; ++l) r[l] = mb_exp(a[l]); break;
        case 1: for (int l = 0; l < L; ++l) r[l] = mb_expm1(a[l]); break;
        case 2: for (int l = 0; l < L; ++l) r[l] = mb_tanh(a[l]); break;
        case 3: for (int l = 0; l < L; ++l) r[l] = mb_sin(a[l]); break;
        case 4: for (int l = 0; l < L; ++l) r[l] = mb_cos(a[l]); break;
        }
    }
}
"""
