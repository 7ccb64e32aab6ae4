/* The hand-written floor: bench_rollout's loss and its gradient for K nets, written by hand in SIMD C.

   One n-unit CTRNN per lane, T dx/dt = -x + sigmoid(W x) + I e_0, explicit Euler (dt), targets on units
   n-2 and n-1: E = dt sum_k w_k [(x_{n-2}(t_{k+1}) - y1)^2 + (x_{n-1}(t_{k+1}) - y2)^2], y1 = 0.5 + 0.45
   sin(c t), y2 = 0.5 + 0.45 cos(c t), c = (1 + I) 2 pi / 10; the gradient in W (column-major, as
   motorblocks lays out p) and T.  What a person would write for exactly this task: lane vectors of L
   doubles (GCC's vector extensions), the states and sigmoids of every step stored (no tape beyond them),
   the reverse sweep by hand, sin and cos from one reduction.  Its exp, sin and cos are the lane kernels'
   own (solvers/kernels/clib.py, included as mb_clib.h, vectorised by gcc), so the comparison is of
   everything but the math library.

   Compiled by bench_kernels.py with -DN=<units> -DL=<lanes>; laid out as the lane kernels' blocks:
   block b holds nets b L .. b L + L - 1, element i of lane l at [i L + l].  Not part of the library. */
#include <pthread.h>
#include <stdlib.h>
#include "mb_clib.h"

#define NP (N * N + N)
typedef double vd __attribute__((vector_size(8 * L)));

static inline vd vload(const double *p) { vd v; memcpy(&v, p, sizeof v); return v; }
static inline void vstore(double *p, vd v) { memcpy(p, &v, sizeof v); }
static inline vd splat(double a) { vd v; for (int l = 0; l < L; ++l) v[l] = a; return v; }

static inline vd vexp(vd a) {
    double x[L], y[L];
    memcpy(x, &a, sizeof x);
    for (int l = 0; l < L; ++l) y[l] = mb_exp(x[l]);
    return vload(y);
}

/* sin and cos of a (|a| < 1e5) from one reduction */
static inline void vsincos(vd a, vd *s, vd *c) {
    double x[L], ys[L], yc[L];
    memcpy(x, &a, sizeof x);
    for (int l = 0; l < L; ++l) {
        int64_t k;
        double r = mb_reduce_pio2(x[l], &k);
        double sp = mb_sin_poly(r), cp = mb_cos_poly(r);
        ys[l] = mb_quadrant(k, sp, cp);
        yc[l] = mb_quadrant(k + 1, sp, cp);
    }
    *s = vload(ys);
    *c = vload(yc);
}

long floor_work(long steps) { return (long)steps * (2 * N + 2) * L; }

/* one block: X0 (N, L), I (L), P (NP, L) -> E (L), G (NP, L); work: floor_work(steps) doubles */
static void floor_block(long steps, double dt, const double *w, const double *X0, const double *Iv, const double *P,
                        double *E, double *G, double *work) {
    vd W[N * N], T[N], x[N], xb[N], gW[N * N], gT[N];
    double *XS = work, *SS = XS + steps * N * L, *ES = SS + steps * N * L;
    for (int q = 0; q < N * N; ++q) { W[q] = vload(P + q * L); gW[q] = splat(0.0); }
    for (int i = 0; i < N; ++i) { T[i] = vload(P + (N * N + i) * L); x[i] = vload(X0 + i * L); gT[i] = splat(0.0); }
    const vd I = vload(Iv), c = (1.0 + I) * splat(0x1.41b2f769cf0e0p-1), one = splat(1.0);
    vd e = splat(0.0);
    for (long k = 0; k < steps; ++k) {
        double *xs = XS + k * N * L, *ss = SS + k * N * L;
        vd xn[N];
        for (int i = 0; i < N; ++i) vstore(xs + i * L, x[i]);
        for (int i = 0; i < N; ++i) {
            vd a = W[i] * x[0];
            for (int j = 1; j < N; ++j) a += W[i + j * N] * x[j];
            vd s = one / (one + vexp(-a));
            vstore(ss + i * L, s);
            vd num = s - x[i];
            if (i == 0) num += I;
            xn[i] = x[i] + splat(dt) * (num / T[i]);
        }
        for (int i = 0; i < N; ++i) x[i] = xn[i];
        vd sn, cs;
        vsincos(c * splat((double)(k + 1) * dt), &sn, &cs);
        vd e1 = x[N - 2] - (0.5 + 0.45 * sn), e2 = x[N - 1] - (0.5 + 0.45 * cs);
        vstore(ES + (2 * k) * L, e1);
        vstore(ES + (2 * k + 1) * L, e2);
        e += splat(dt * w[k]) * (e1 * e1 + e2 * e2);
    }
    vstore(E, e);
    for (int i = 0; i < N; ++i) xb[i] = splat(0.0);
    for (long k = steps - 1; k >= 0; --k) {
        const double *xs = XS + k * N * L, *ss = SS + k * N * L;
        vd g2 = splat(2.0 * dt * w[k]);
        xb[N - 2] += g2 * vload(ES + (2 * k) * L);
        xb[N - 1] += g2 * vload(ES + (2 * k + 1) * L);
        vd q[N], h[N], xk[N];
        for (int i = 0; i < N; ++i) {
            vd s = vload(ss + i * L);
            xk[i] = vload(xs + i * L);
            h[i] = xb[i] * splat(dt) / T[i];
            vd num = s - xk[i];
            if (i == 0) num += I;
            gT[i] -= h[i] * (num / T[i]);
            q[i] = h[i] * (s * (one - s));
        }
        for (int j = 0; j < N; ++j) {
            vd v = xb[j] - h[j];
            for (int i = 0; i < N; ++i) {
                gW[i + j * N] += q[i] * xk[j];
                v += W[i + j * N] * q[i];
            }
            xb[j] = v;
        }
    }
    for (int q = 0; q < N * N; ++q) vstore(G + q * L, gW[q]);
    for (int i = 0; i < N; ++i) vstore(G + (N * N + i) * L, gT[i]);
}

struct job { long b0, b1, steps; double dt; const double *w, *X0, *I, *P; double *E, *G, *work; };

static void *run_job(void *arg) {
    struct job *j = arg;
    for (long b = j->b0; b < j->b1; ++b)
        floor_block(j->steps, j->dt, j->w, j->X0 + b * N * L, j->I + b * L, j->P + b * NP * L, j->E + b * L,
                    j->G + b * NP * L, j->work);
    return NULL;
}

/* nb blocks over `threads` POSIX threads (contiguous, the first threads taking the extra block), each with its
   own floor_work(steps) doubles of work */
int floor_run(int threads, long nb, long steps, double dt, const double *w, const double *X0, const double *I,
              const double *P, double *E, double *G, double *work) {
    pthread_t tid[64];
    struct job job[64];
    if (threads < 1) threads = 1;
    if (threads > nb) threads = (int)nb;
    if (threads > 64) threads = 64;
    long b = 0, stride = floor_work(steps);
    for (int i = 0; i < threads; ++i) {
        long n = nb / threads + (i < nb % threads);
        job[i] = (struct job){b, b + n, steps, dt, w, X0, I, P, E, G, work + i * stride};
        b += n;
    }
    for (int i = 1; i < threads; ++i) pthread_create(&tid[i], NULL, run_job, &job[i]);
    run_job(&job[0]);
    for (int i = 1; i < threads; ++i) pthread_join(tid[i], NULL);
    return 0;
}
