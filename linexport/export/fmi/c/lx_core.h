/*
 * linexport FMU core: the instance, its variables and the two co-simulation steppers, shared by the FMI 2.0
 * and FMI 3.0 layers (lx_fmi2.c, lx_fmi3.c).  ISO C99.  Every function here is static: a process that loads
 * several linexport FMUs with global symbol scope binds each FMU to its own code.  The model's equations are
 * CasADi-generated functions named by the model identifier (lx_model.h).
 *
 * Value references (the same in FMI 2.0 and 3.0):
 *   0                    time (declared in FMI 3.0 only)
 *   LX_VR_X + i          continuous state i            i < LX_NX
 *   LX_VR_DX + i         its derivative
 *   LX_VR_U + i          input i                       i < LX_NU
 *   LX_VR_Y + i          output i                      i < LX_NY
 *   LX_VR_P + i          tunable parameter i           i < LX_NP
 */
#ifndef LX_CORE_H
#define LX_CORE_H

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lx_model.h"

#define LX_VR_X 1u
#define LX_VR_DX (LX_VR_X + LX_NX)
#define LX_VR_U (LX_VR_DX + LX_NX)
#define LX_VR_Y (LX_VR_U + LX_NU)
#define LX_VR_P (LX_VR_Y + LX_NY)
#define LX_VR_END (LX_VR_P + LX_NP)

/* C99 has no zero-size arrays */
#define LX_A(n) ((n) > 0 ? (n) : 1)
#define LX_NXA LX_A(LX_NX)
#define LX_NUA LX_A(LX_NU)
#define LX_NYA LX_A(LX_NY)
#define LX_NPA LX_A(LX_NP)
/* the linear plant's affine map [A B c]: nx rows, nx + nu + 1 columns, column-major */
#define LX_NAUG (LX_NX + LX_NU + 1)

#define LX_SERIAL_MAGIC 0x4C58464DUL /* "LXFM" */

typedef enum { LX_OK = 0, LX_WARNING = 1, LX_DISCARD = 2, LX_ERROR = 3, LX_FATAL = 4 } lx_status;

typedef enum {
    LX_INSTANTIATED, LX_INITIALIZATION, LX_EVENT, LX_CONTINUOUS, LX_STEP, LX_TERMINATED
} lx_mode;

typedef void (*lx_logger)(void *env, const char *instance, lx_status status, const char *category,
                          const char *message);

/* Everything an FMU state holds: plain data, copied and serialized as bytes. */
typedef struct {
    unsigned long magic;
    double time;
    double x[LX_NXA];
    double u[LX_NUA];
    double p[LX_NPA];
    double h_internal; /* the nonlinear stepper's last accepted step (0: none yet) */
    int mode;
} lx_snapshot;

typedef struct {
    lx_snapshot s;
    int is_cs;
    int logging;
    char name[128];
    void *env;
    lx_logger log;
    /* evaluation cache of the derivatives and outputs at s */
    int valid;
    double xdot[LX_NXA];
    double y[LX_NYA];
    /* CasADi work memory, sized for every generated function */
    const double **arg;
    double **res;
    long long *iw;
    double *w;
    /* zero-order hold: [A B c], and Phi, Gamma of the last step size */
    double *aug;
    double *zoh;     /* nx x (nx + nu + 1): [Phi Gamma gamma] */
    double zoh_h;
    double *scratch; /* expm work */
} lx_instance;

static void lx_log(lx_instance *c, lx_status status, const char *category, const char *fmt, ...) {
    char message[512];
    va_list ap;
    if (!c->log || (status == LX_OK && !c->logging)) return;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    c->log(c->env, c->name, status, category, message);
}

/* ---------------------------------------------------------------- CasADi calls */

static void lx_grow(long long *have, casadi_int need) {
    if ((long long)need > *have) *have = (long long)need;
}

static int lx_work_size(long long *n_arg, long long *n_res, long long *n_iw, long long *n_w) {
    casadi_int a, r, i, w;
    *n_arg = *n_res = *n_iw = *n_w = 1;
#define LX_GROW(f) \
    do { \
        if (f(&a, &r, &i, &w)) return 1; \
        lx_grow(n_arg, a); lx_grow(n_res, r); lx_grow(n_iw, i); lx_grow(n_w, w); \
    } while (0)
    LX_GROW(LX_F_ODE_WORK);
    LX_GROW(LX_F_FWD_WORK);
#ifdef LX_F_STEP_WORK
    LX_GROW(LX_F_STEP_WORK);
#endif
#undef LX_GROW
    return 0;
}

static int lx_finite(const double *v, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!(v[i] - v[i] == 0.0)) return 0;
    return 1;
}

/* xdot, y at (x, u, p) */
static lx_status lx_ode(lx_instance *c, const double *x, double *xdot, double *y) {
    c->arg[0] = x; c->arg[1] = c->s.u; c->arg[2] = c->s.p;
    c->res[0] = xdot; c->res[1] = y;
    if (LX_F_ODE(c->arg, c->res, (casadi_int *)c->iw, c->w, 0)) {
        lx_log(c, LX_ERROR, "logStatusError", "the model equations failed at t = %g", c->s.time);
        return LX_ERROR;
    }
    if (!lx_finite(xdot, LX_NX) || !lx_finite(y, LX_NY)) {
        lx_log(c, LX_ERROR, "logStatusError", "the model equations are not finite at t = %g", c->s.time);
        return LX_ERROR;
    }
    return LX_OK;
}

static lx_status lx_evaluate(lx_instance *c) {
    lx_status st;
    if (c->valid) return LX_OK;
    st = lx_ode(c, c->s.x, c->xdot, c->y);
    if (st == LX_OK) c->valid = 1;
    return st;
}

/* the directional derivative (dxdot, dy) along (dx, du) at the current state */
static lx_status lx_forward(lx_instance *c, const double *dx, const double *du, double *dxdot, double *dy) {
    c->arg[0] = c->s.x; c->arg[1] = c->s.u; c->arg[2] = c->s.p; c->arg[3] = dx; c->arg[4] = du;
    c->res[0] = dxdot; c->res[1] = dy;
    if (LX_F_FWD(c->arg, c->res, (casadi_int *)c->iw, c->w, 0)) {
        lx_log(c, LX_ERROR, "logStatusError", "the directional derivative failed at t = %g", c->s.time);
        return LX_ERROR;
    }
    return LX_OK;
}

/* ---------------------------------------------------------------- life cycle */

static void lx_reset(lx_instance *c) {
    static const double x0[LX_NXA] = LX_X_START, u0[LX_NUA] = LX_U_START, p0[LX_NPA] = LX_P_START;
    memset(&c->s, 0, sizeof c->s);
    c->s.magic = LX_SERIAL_MAGIC;
    memcpy(c->s.x, x0, sizeof x0);
    memcpy(c->s.u, u0, sizeof u0);
    memcpy(c->s.p, p0, sizeof p0);
    c->s.mode = LX_INSTANTIATED;
    c->valid = 0;
    c->zoh_h = -1.0;
}

static void lx_free(lx_instance *c) {
    if (!c) return;
    free((void *)c->arg); free(c->res); free(c->iw); free(c->w);
    free(c->aug); free(c->zoh); free(c->scratch);
    free(c);
}

static lx_instance *lx_new(const char *name, int is_cs, int logging, void *env, lx_logger log) {
    long long n_arg, n_res, n_iw, n_w;
    lx_instance *c = (lx_instance *)calloc(1, sizeof(lx_instance));
    if (!c) return NULL;
    c->is_cs = is_cs; c->logging = logging; c->env = env; c->log = log;
    strncpy(c->name, name ? name : "", sizeof c->name - 1);
    if (lx_work_size(&n_arg, &n_res, &n_iw, &n_w)) { lx_free(c); return NULL; }
    c->arg = (const double **)calloc((size_t)n_arg, sizeof(double *));
    c->res = (double **)calloc((size_t)n_res, sizeof(double *));
    c->iw = (long long *)calloc((size_t)n_iw, sizeof(long long));
    c->w = (double *)calloc((size_t)n_w, sizeof(double));
    if (!c->arg || !c->res || !c->iw || !c->w) { lx_free(c); return NULL; }
#if LX_LINEAR
    c->aug = (double *)calloc((size_t)LX_NAUG * LX_NAUG, sizeof(double));
    c->zoh = (double *)calloc((size_t)LX_NAUG * LX_NAUG, sizeof(double));
    c->scratch = (double *)calloc((size_t)8 * LX_NAUG * LX_NAUG + LX_NAUG, sizeof(double));
    if (!c->aug || !c->zoh || !c->scratch) { lx_free(c); return NULL; }
#endif
    lx_reset(c);
    return c;
}

/* ---------------------------------------------------------------- variables */

static lx_status lx_get(lx_instance *c, unsigned int vr, int time_declared, double *value) {
    lx_status st;
    if (vr == 0 && time_declared) { *value = c->s.time; return LX_OK; }
    if (vr >= LX_VR_X && vr < LX_VR_DX) { *value = c->s.x[vr - LX_VR_X]; return LX_OK; }
    if (vr >= LX_VR_U && vr < LX_VR_Y) { *value = c->s.u[vr - LX_VR_U]; return LX_OK; }
    if (vr >= LX_VR_P && vr < LX_VR_END) { *value = c->s.p[vr - LX_VR_P]; return LX_OK; }
    if ((vr >= LX_VR_DX && vr < LX_VR_U) || (vr >= LX_VR_Y && vr < LX_VR_P)) {
        if ((st = lx_evaluate(c)) != LX_OK) return st;
        *value = vr < LX_VR_U ? c->xdot[vr - LX_VR_DX] : c->y[vr - LX_VR_Y];
        return LX_OK;
    }
    lx_log(c, LX_ERROR, "logStatusError", "unknown value reference %u (this FMU has %u to %u%s)", vr,
           LX_VR_X, LX_VR_END - 1, time_declared ? ", and 0 for time" : "");
    return LX_ERROR;
}

static lx_status lx_set(lx_instance *c, unsigned int vr, double value) {
    int before_init = c->s.mode == LX_INSTANTIATED || c->s.mode == LX_INITIALIZATION;
    if (!(value - value == 0.0)) {
        lx_log(c, LX_ERROR, "logStatusError", "value reference %u: the value is not finite", vr);
        return LX_ERROR;
    }
    if (vr >= LX_VR_X && vr < LX_VR_DX) {
        if (!before_init) {
            lx_log(c, LX_ERROR, "logStatusError", "state %u can be set only before initialization ends", vr);
            return LX_ERROR;
        }
        c->s.x[vr - LX_VR_X] = value;
    } else if (vr >= LX_VR_U && vr < LX_VR_Y) {
        c->s.u[vr - LX_VR_U] = value;
    } else if (vr >= LX_VR_P && vr < LX_VR_END) {
        if (c->s.mode == LX_CONTINUOUS) {
            lx_log(c, LX_ERROR, "logStatusError", "parameter %u is tunable in event or step mode only", vr);
            return LX_ERROR;
        }
        c->s.p[vr - LX_VR_P] = value;
    } else if (vr == 0 || (vr >= LX_VR_DX && vr < LX_VR_U) || (vr >= LX_VR_Y && vr < LX_VR_P)) {
        lx_log(c, LX_ERROR, "logStatusError", "value reference %u is computed and cannot be set", vr);
        return LX_ERROR;
    } else {
        lx_log(c, LX_ERROR, "logStatusError", "unknown value reference %u (this FMU has %u to %u)", vr, LX_VR_X,
               LX_VR_END - 1);
        return LX_ERROR;
    }
    c->valid = 0;
    return LX_OK;
}

/* d(unknowns)/d(knowns) * seed: unknowns are derivatives or outputs, knowns states or inputs */
static lx_status lx_directional(lx_instance *c, const unsigned int *unknown, size_t n_unknown,
                                const unsigned int *known, size_t n_known, const double *seed, double *sens) {
    double dx[LX_NXA], du[LX_NUA], dxdot[LX_NXA], dy[LX_NYA];
    size_t i;
    lx_status st;
    memset(dx, 0, sizeof dx); memset(du, 0, sizeof du);
    for (i = 0; i < n_known; i++) {
        unsigned int vr = known[i];
        if (vr >= LX_VR_X && vr < LX_VR_DX) dx[vr - LX_VR_X] += seed[i];
        else if (vr >= LX_VR_U && vr < LX_VR_Y) du[vr - LX_VR_U] += seed[i];
        else {
            lx_log(c, LX_ERROR, "logStatusError", "directional derivative: known %u is not a state or an input", vr);
            return LX_ERROR;
        }
    }
    for (i = 0; i < n_unknown; i++) {
        unsigned int vr = unknown[i];
        if (!((vr >= LX_VR_DX && vr < LX_VR_U) || (vr >= LX_VR_Y && vr < LX_VR_P))) {
            lx_log(c, LX_ERROR, "logStatusError", "directional derivative: unknown %u is not a derivative or an "
                   "output", vr);
            return LX_ERROR;
        }
    }
    if ((st = lx_forward(c, dx, du, dxdot, dy)) != LX_OK) return st;
    for (i = 0; i < n_unknown; i++) {
        unsigned int vr = unknown[i];
        sens[i] = vr < LX_VR_U ? dxdot[vr - LX_VR_DX] : dy[vr - LX_VR_Y];
    }
    return LX_OK;
}

/* ---------------------------------------------------------------- FMU state */

static lx_snapshot *lx_snapshot_get(lx_instance *c, lx_snapshot *into) {
    lx_snapshot *s = into ? into : (lx_snapshot *)malloc(sizeof(lx_snapshot));
    if (s) *s = c->s;
    return s;
}

static lx_status lx_snapshot_set(lx_instance *c, const lx_snapshot *s) {
    if (!s || s->magic != LX_SERIAL_MAGIC) {
        lx_log(c, LX_ERROR, "logStatusError", "not an FMU state of this FMU");
        return LX_ERROR;
    }
    c->s = *s;
    c->valid = 0;
    return LX_OK;
}

static size_t lx_serialized_size(void) { return sizeof(lx_snapshot); }

static lx_status lx_deserialize(lx_instance *c, const unsigned char *bytes, size_t size, lx_snapshot *into) {
    if (size != sizeof(lx_snapshot)) {
        lx_log(c, LX_ERROR, "logStatusError", "serialized FMU state of %lu bytes, expected %lu", (unsigned long)size,
               (unsigned long)sizeof(lx_snapshot));
        return LX_ERROR;
    }
    memcpy(into, bytes, size);
    if (into->magic != LX_SERIAL_MAGIC) {
        lx_log(c, LX_ERROR, "logStatusError", "serialized FMU state: not a state of this FMU");
        return LX_ERROR;
    }
    return LX_OK;
}

/* ---------------------------------------------------------------- co-simulation */

#if LX_LINEAR
/* dense column-major n x n helpers for the matrix exponential */
static void lx_matmul(int n, const double *a, const double *b, double *out) {
    int i, j, k;
    for (j = 0; j < n; j++) {
        for (i = 0; i < n; i++) out[i + j * n] = 0.0;
        for (k = 0; k < n; k++) {
            double bkj = b[k + j * n];
            if (bkj != 0.0)
                for (i = 0; i < n; i++) out[i + j * n] += a[i + k * n] * bkj;
        }
    }
}

static double lx_norm1(int n, const double *a) {
    double best = 0.0;
    int i, j;
    for (j = 0; j < n; j++) {
        double s = 0.0;
        for (i = 0; i < n; i++) s += fabs(a[i + j * n]);
        if (s > best) best = s;
    }
    return best;
}

/* solve Q X = P in place (P becomes X) by LU with partial pivoting; nonzero if Q is singular */
static int lx_solve(int n, double *q, double *p, int *perm) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int piv = k;
        double big = fabs(q[k + k * n]);
        for (i = k + 1; i < n; i++)
            if (fabs(q[i + k * n]) > big) { big = fabs(q[i + k * n]); piv = i; }
        if (big == 0.0) return 1;
        perm[k] = piv;
        if (piv != k) {
            for (j = 0; j < n; j++) {
                double t = q[k + j * n]; q[k + j * n] = q[piv + j * n]; q[piv + j * n] = t;
                t = p[k + j * n]; p[k + j * n] = p[piv + j * n]; p[piv + j * n] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            double l = q[i + k * n] / q[k + k * n];
            q[i + k * n] = l;
            if (l != 0.0) {
                for (j = k + 1; j < n; j++) q[i + j * n] -= l * q[k + j * n];
                for (j = 0; j < n; j++) p[i + j * n] -= l * p[k + j * n];
            }
        }
    }
    for (j = 0; j < n; j++)
        for (i = n - 1; i >= 0; i--) {
            double s = p[i + j * n];
            for (k = i + 1; k < n; k++) s -= q[i + k * n] * p[k + j * n];
            p[i + j * n] = s / q[i + i * n];
        }
    return 0;
}

/*
 * exp(a) for the n x n matrix a, into e: scaling and squaring with the Pade approximant of degree 3, 5, 7, 9
 * or 13 (N. J. Higham, SIAM J. Matrix Anal. Appl. 26(4), 2005, Algorithm 2.3; the method of MATLAB's and
 * SciPy's expm).  w holds 8 n^2 + n doubles.
 */
static int lx_expm(int n, const double *a, double *e, double *w) {
    static const double theta[5] = {1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                                    2.097847961257068e0, 5.371920351148152e0};
    static const int degree[5] = {3, 5, 7, 9, 13};
    static const double b3[4] = {120., 60., 12., 1.};
    static const double b5[6] = {30240., 15120., 3360., 420., 30., 1.};
    static const double b7[8] = {17297280., 8648640., 1995840., 277200., 25200., 1512., 56., 1.};
    static const double b9[10] = {17643225600., 8821612800., 2075673600., 302702400., 30270240., 2162160.,
                                  110880., 3960., 90., 1.};
    static const double b13[14] = {64764752532480000., 32382376266240000., 7771770303897600., 1187353796428800.,
                                   129060195264000., 10559470521600., 670442572800., 33522128640., 1323241920.,
                                   40840800., 960960., 16380., 182., 1.};
    const int nn = n * n;
    double *as = w, *a2 = w + nn, *a4 = w + 2 * nn, *a6 = w + 3 * nn, *u = w + 4 * nn, *v = w + 5 * nn,
           *t = w + 6 * nn, *q = w + 7 * nn;
    int *perm = (int *)(w + 8 * nn); /* n doubles hold n ints */
    double norm = lx_norm1(n, a);
    int m = 13, s = 0, i, j, k;
    const double *b;
    for (k = 0; k < 5; k++)
        if (norm <= theta[k]) { m = degree[k]; break; }
    if (m == 13 && norm > theta[4]) {
        s = (int)ceil(log2(norm / theta[4]));
        if (s < 0) s = 0;
    }
    for (i = 0; i < nn; i++) as[i] = ldexp(a[i], -s);
    lx_matmul(n, as, as, a2);
    if (m == 13) {
        /* fewer squarings where the norms of powers allow (Al-Mohy & Higham, SIAM J. Matrix Anal. Appl.
           31(3), 2009, Thm. 4.2: the Pade error is bounded through max(|A^4|^(1/4), |A^6|^(1/6)), which for a
           non-normal A can be far below |A|; scaling by powers of 2 is exact, so the powers are rescaled) */
        double eta;
        int less;
        lx_matmul(n, a2, a2, a4);
        lx_matmul(n, a4, a2, a6);
        eta = pow(lx_norm1(n, a4), 0.25);
        if (pow(lx_norm1(n, a6), 1.0 / 6.0) > eta) eta = pow(lx_norm1(n, a6), 1.0 / 6.0);
        less = s > 0 && eta > 0.0 ? (int)floor(log2(theta[4] / eta)) : 0;
        if (less > s) less = s;
        if (less > 0) {
            s -= less;
            for (i = 0; i < nn; i++) {
                as[i] = ldexp(as[i], less); a2[i] = ldexp(a2[i], 2 * less);
                a4[i] = ldexp(a4[i], 4 * less); a6[i] = ldexp(a6[i], 6 * less);
            }
        }
    }
    b = m == 3 ? b3 : m == 5 ? b5 : m == 7 ? b7 : m == 9 ? b9 : b13;
    if (m < 13) {
        /* u = as * sum_k b[2k+1] a2^k, v = sum_k b[2k] a2^k */
        double *pw = a4; /* current power of a2 */
        for (i = 0; i < nn; i++) { t[i] = 0.0; v[i] = 0.0; pw[i] = 0.0; }
        for (i = 0; i < n; i++) pw[i + i * n] = 1.0;
        for (k = 0; 2 * k <= m; k++) {
            for (i = 0; i < nn; i++) { v[i] += b[2 * k] * pw[i]; t[i] += b[2 * k + 1] * pw[i]; }
            if (2 * k + 2 <= m) { lx_matmul(n, pw, a2, a6); memcpy(pw, a6, (size_t)nn * sizeof(double)); }
        }
        lx_matmul(n, as, t, u);
    } else {
        for (i = 0; i < nn; i++) t[i] = b[13] * a6[i] + b[11] * a4[i] + b[9] * a2[i];
        lx_matmul(n, a6, t, u);
        for (i = 0; i < nn; i++) u[i] += b[7] * a6[i] + b[5] * a4[i] + b[3] * a2[i];
        for (i = 0; i < n; i++) u[i + i * n] += b[1];
        lx_matmul(n, as, u, t);
        memcpy(u, t, (size_t)nn * sizeof(double));
        for (i = 0; i < nn; i++) t[i] = b[12] * a6[i] + b[10] * a4[i] + b[8] * a2[i];
        lx_matmul(n, a6, t, v);
        for (i = 0; i < nn; i++) v[i] += b[6] * a6[i] + b[4] * a4[i] + b[2] * a2[i];
        for (i = 0; i < n; i++) v[i + i * n] += b[0];
    }
    for (i = 0; i < nn; i++) { q[i] = v[i] - u[i]; e[i] = v[i] + u[i]; }
    if (lx_solve(n, q, e, perm)) return 1;
    for (j = 0; j < s; j++) {
        lx_matmul(n, e, e, t);
        memcpy(e, t, (size_t)nn * sizeof(double));
    }
    return 0;
}

/* [A B c] of xdot = A x + B u + c, from the generated equations (exact: they are affine) */
static lx_status lx_affine_map(lx_instance *c) {
    double dx[LX_NXA], du[LX_NUA], col[LX_NXA], dy[LX_NYA], x0[LX_NXA], u_saved[LX_NUA];
    int i, j;
    lx_status st;
    memset(c->aug, 0, (size_t)LX_NAUG * LX_NAUG * sizeof(double));
    for (j = 0; j < LX_NX + LX_NU; j++) {
        memset(dx, 0, sizeof dx); memset(du, 0, sizeof du);
        if (j < LX_NX) dx[j] = 1.0; else du[j - LX_NX] = 1.0;
        if ((st = lx_forward(c, dx, du, col, dy)) != LX_OK) return st;
        for (i = 0; i < LX_NX; i++) c->aug[i + j * LX_NAUG] = col[i];
    }
    memset(x0, 0, sizeof x0);
    memcpy(u_saved, c->s.u, sizeof u_saved);
    memset(c->s.u, 0, sizeof c->s.u);
    st = lx_ode(c, x0, col, dy);
    memcpy(c->s.u, u_saved, sizeof u_saved);
    if (st != LX_OK) return st;
    for (i = 0; i < LX_NX; i++) c->aug[i + (LX_NX + LX_NU) * LX_NAUG] = col[i];
    return LX_OK;
}

/* x(t + h) = Phi x + Gamma u + gamma, exact for inputs held over the step */
static lx_status lx_step(lx_instance *c, double h) {
    double xn[LX_NXA];
    int i, j;
    lx_status st;
    if (h != c->zoh_h) {
        if (c->zoh_h < 0.0 && (st = lx_affine_map(c)) != LX_OK) return st;
        for (i = 0; i < LX_NAUG * LX_NAUG; i++) c->zoh[i] = c->aug[i] * h;
        if (lx_expm(LX_NAUG, c->zoh, c->zoh, c->scratch) || !lx_finite(c->zoh, (size_t)LX_NAUG * LX_NAUG)) {
            lx_log(c, LX_ERROR, "logStatusError", "the zero-order-hold matrices for step %g are not finite", h);
            c->zoh_h = -1.0;
            return LX_ERROR;
        }
        c->zoh_h = h;
    }
    for (i = 0; i < LX_NX; i++) {
        double s = c->zoh[i + (LX_NX + LX_NU) * LX_NAUG];
        for (j = 0; j < LX_NX; j++) s += c->zoh[i + j * LX_NAUG] * c->s.x[j];
        for (j = 0; j < LX_NU; j++) s += c->zoh[i + (LX_NX + j) * LX_NAUG] * c->s.u[j];
        xn[i] = s;
    }
    memcpy(c->s.x, xn, sizeof xn);
    c->s.time += h;
    c->valid = 0;
    return LX_OK;
}
#else
/* one step of CasADi's generated Radau IIA collocation (order 5) from x over h, into xf; 0 if finite */
static int lx_radau(lx_instance *c, const double *x, double h, double *xf) {
    c->arg[0] = x; c->arg[1] = c->s.u; c->arg[2] = c->s.p; c->arg[3] = &h;
    c->res[0] = xf;
    if (LX_F_STEP(c->arg, c->res, (casadi_int *)c->iw, c->w, 0)) return 1;
    return !lx_finite(xf, LX_NX);
}

/*
 * Integrate over the communication step h with the generated Radau step, the local error estimated by step
 * doubling (the two half steps against the full one, Richardson's estimate (x2 - x1) / (2^p - 1) with p = 3,
 * the stage order that stiff problems keep) in the weighted RMS norm with rtol = atol = LX_TOLERANCE.
 */
static lx_status lx_step(lx_instance *c, double h) {
    double full[LX_NXA], half[LX_NXA], two[LX_NXA];
    const double t_end = c->s.time + h, tol = LX_TOLERANCE;
    double next = c->s.h_internal > 0.0 ? c->s.h_internal : h; /* the step the error control asks for */
    int rejected = 0;
    while (c->s.time < t_end) {
        double err = 0.0, factor, dt = next;
        int i, failed;
        if (dt > t_end - c->s.time) dt = t_end - c->s.time;
        if (dt <= 1e-14 * (1.0 + fabs(c->s.time)) || rejected > 200) {
            lx_log(c, LX_ERROR, "logStatusError", "the integrator cannot meet tolerance %g at t = %g (step %g)",
                   tol, c->s.time, dt);
            return LX_ERROR;
        }
        failed = lx_radau(c, c->s.x, dt, full) || lx_radau(c, c->s.x, 0.5 * dt, half) ||
                 lx_radau(c, half, 0.5 * dt, two);
        if (!failed) {
            for (i = 0; i < LX_NX; i++) {
                double e = (two[i] - full[i]) / 7.0 / (tol * (1.0 + fabs(two[i])));
                err += e * e;
            }
            err = sqrt(err / (LX_NX > 0 ? LX_NX : 1));
        }
        if (failed || !(err <= 1.0)) {
            factor = failed || !(err == err) ? 0.25 : 0.9 * pow(err, -0.25);
            next = dt * (factor > 0.2 ? factor : 0.2);
            rejected++;
            continue;
        }
        memcpy(c->s.x, two, sizeof two);
        c->s.time = t_end - c->s.time <= dt ? t_end : c->s.time + dt;
        factor = err > 0.0 ? 0.9 * pow(err, -0.25) : 5.0;
        if (dt == next || factor < 1.0) next = dt * (factor > 5.0 ? 5.0 : factor); /* a clipped last step keeps next */
        c->s.h_internal = next;
        rejected = 0;
    }
    c->valid = 0;
    return LX_OK;
}
#endif

/* a communication step; a step that fails leaves the instance where it was (the importer may retry) */
static lx_status lx_advance(lx_instance *c, double h) {
    lx_snapshot saved = c->s;
    lx_status st = lx_step(c, h);
    if (st != LX_OK) {
        c->s = saved;
        c->valid = 0;
    }
    return st;
}

#endif
