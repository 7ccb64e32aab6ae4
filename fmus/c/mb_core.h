/* The version-neutral core of motorblocks' FMUs.
 *
 * Written by motorblocks (fmus/c/mb_core.h) and included by the FMI 2.0 and the FMI 3.0 front
 * (fmi2_model.c, fmi3_model.c), which map their version's functions onto these.  The model itself is
 * in model_config.h (sizes, value references, start values, bounds, names, the generated functions)
 * and in the CasADi-generated source it includes.
 *
 * Value references index one flat array per instance, laid out by the exporter (fmus/_layout.py,
 * written into model_config.h as MB_VR_*):
 *
 *     0                time
 *     VR_X  .. +NX     continuous states
 *     VR_DX .. +NX     their derivatives             (computed)
 *     VR_U  .. +NU     inputs
 *     VR_Y  .. +NY     outputs                       (computed)
 *     VR_P  .. +NP     tunable parameters
 *
 * A state that starts from a parameter (MB_X_FROM_P[i] >= 0: initial="calculated") is that parameter's
 * value throughout the initialization mode, so an importer chooses the start by setting the parameter.
 *
 * Statuses use FMI's numbering, the same in both versions: OK 0, Warning 1, Discard 2, Error 3.
 *
 * A live instance is one in the registry (mb_find): a pointer that was freed, or never was an
 * instance, is refused without reading the memory it points to, so a second FreeInstance is
 * harmless.  FMU states have a registry of their own (mb_state_live), for the same reason.  Every
 * value set is checked: finite, and inside the variable's [min, max]; so is every value of an FMU
 * state that is set or deserialized, with its mode and interface kind.
 *
 * Every function checks the state of the FMI state machine it is called in (mb_check_mode, with the
 * modes the front allows for each interface kind) and names that state when it refuses.
 *
 * Co-Simulation steps the model with the diagram's own fixed-step method (MB_METHOD) at its step
 * MB_DT inside each communication step (a shorter last step where the communication step is not
 * a multiple of it), inputs held at the values set before the step; there are no events, so
 * neither early return nor event handling is needed.  A communication step takes at most
 * MB_MAX_STEPS diagram steps and must advance time.
 */
#ifndef MB_CORE_H
#define MB_CORE_H

#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_config.h"

#define MB_OK 0
#define MB_WARNING 1
#define MB_ERROR 3

#define VR_TIME 0u
#define VR_X ((unsigned)MB_VR_X)
#define VR_DX ((unsigned)MB_VR_DX)
#define VR_U ((unsigned)MB_VR_U)
#define VR_Y ((unsigned)MB_VR_Y)
#define VR_P ((unsigned)MB_VR_P)
#define VR_END ((unsigned)MB_VR_END)

typedef enum {
    ModeInstantiated = 1,
    ModeInitialization = 2,
    ModeEvent = 4,
    ModeContinuousTime = 8,
    ModeStep = 16, /* Co-Simulation: between communication points */
    ModeTerminated = 32
} Mode;

/* the modes an instance of each interface kind can be in (Co-Simulation has no Event Mode: hasEventMode is false) */
#define MB_ME_MODES (ModeInstantiated | ModeInitialization | ModeEvent | ModeContinuousTime | ModeTerminated)
#define MB_CS_MODES (ModeInstantiated | ModeInitialization | ModeStep | ModeTerminated)

/* log categories (bit flags), named as FMI 3.0 recommends; FMI 2.0 declares the same names */
#define MB_LOG_EVENTS 1u
#define MB_LOG_WARNING 2u
#define MB_LOG_ERROR 4u
#define MB_LOG_ALL (MB_LOG_EVENTS | MB_LOG_WARNING | MB_LOG_ERROR)
static const char *const MB_CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusError"};
#define MB_N_CATEGORIES 3

struct MbInstance;
/* hands one formatted message to the front's logger */
typedef void (*mb_emit_fn)(struct MbInstance *s, int status, const char *category, const char *message);

typedef struct MbInstance {
    char *name;
    void *env;     /* the front's environment of the importer's callback */
    void *logger;  /* the importer's callback, as the front stores it */
    mb_emit_fn emit;
    unsigned log_on; /* categories switched on */
    int cs;          /* instantiated for Co-Simulation */
    Mode mode;
    int dirty;       /* derivatives and outputs need recomputing */
    double v[VR_END];
    double seed[VR_END]; /* seeds of directional / adjoint derivatives, by value reference */
    double sens[VR_END]; /* their results, by value reference */
    double x_tmp[MB_NX + 1];
    /* work memory of the CasADi functions */
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
} Instance;

/* -------------------------------------------------------------------------- */
/* The registry of live instances                                             */

static pthread_mutex_t mb_registry_lock = PTHREAD_MUTEX_INITIALIZER;
static Instance **mb_live = NULL;
static size_t mb_n_live = 0, mb_cap_live = 0;

static int mb_register(Instance *s) {
    int ok = 1;
    pthread_mutex_lock(&mb_registry_lock);
    if (mb_n_live == mb_cap_live) {
        size_t cap = mb_cap_live ? 2 * mb_cap_live : 16;
        Instance **grown = (Instance **)realloc(mb_live, cap * sizeof *grown);
        if (grown) {
            mb_live = grown;
            mb_cap_live = cap;
        } else {
            ok = 0;
        }
    }
    if (ok) mb_live[mb_n_live++] = s;
    pthread_mutex_unlock(&mb_registry_lock);
    return ok;
}

/* removes s; 1 if it was live */
static int mb_unregister(const void *p) {
    size_t i;
    int found = 0;
    pthread_mutex_lock(&mb_registry_lock);
    for (i = mb_n_live; i-- > 0;)
        if (mb_live[i] == p) {
            mb_live[i] = mb_live[--mb_n_live];
            found = 1;
            break;
        }
    pthread_mutex_unlock(&mb_registry_lock);
    return found;
}

/* a live instance, or NULL: a null, freed or foreign pointer is never dereferenced */
static Instance *mb_find(const void *p) {
    size_t i;
    Instance *s = NULL;
    if (!p) return NULL;
    pthread_mutex_lock(&mb_registry_lock);
    for (i = mb_n_live; i-- > 0;)
        if (mb_live[i] == p) {
            s = mb_live[i];
            break;
        }
    pthread_mutex_unlock(&mb_registry_lock);
    return s;
}

/* -------------------------------------------------------------------------- */
/* The registry of live FMU states                                            */
/*                                                                            */
/* A state GetFMUState or DeserializeFMUState hands out is live until FreeFMUState, or until the     */
/* instance that made it is freed (FreeInstance frees what the FMU allocated).  A state pointer is   */
/* looked up here before it is read, so a freed, foreign or never-allocated pointer is refused       */
/* without touching the memory it points to.  (A guard field cleared just before free() is no        */
/* guard: the store into memory about to be freed is dead, and the optimiser removes it.)           */

#define MB_STATE_MAGIC 0x4d425331u /* "MBS1" */

/* a snapshot of everything an instance computes from; also the serialized bytes (then the token) */
typedef struct {
    unsigned magic;
    unsigned n;
    int mode;
    int cs;
    double v[VR_END];
} MbState;

typedef struct {
    MbState *st;
    const Instance *owner;
} MbStateEntry;

static MbStateEntry *mb_states = NULL;
static size_t mb_n_states = 0, mb_cap_states = 0;

static int mb_state_register(MbState *st, const Instance *owner) {
    int ok = 1;
    pthread_mutex_lock(&mb_registry_lock);
    if (mb_n_states == mb_cap_states) {
        size_t cap = mb_cap_states ? 2 * mb_cap_states : 16;
        MbStateEntry *grown = (MbStateEntry *)realloc(mb_states, cap * sizeof *grown);
        if (grown) {
            mb_states = grown;
            mb_cap_states = cap;
        } else {
            ok = 0;
        }
    }
    if (ok) {
        mb_states[mb_n_states].st = st;
        mb_states[mb_n_states].owner = owner;
        mb_n_states++;
    }
    pthread_mutex_unlock(&mb_registry_lock);
    return ok;
}

/* the live state p points to, or NULL: the pointer is only compared, never dereferenced */
static MbState *mb_state_live(const void *p) {
    size_t i;
    MbState *st = NULL;
    if (!p) return NULL;
    pthread_mutex_lock(&mb_registry_lock);
    for (i = mb_n_states; i-- > 0;)
        if (mb_states[i].st == p) {
            st = mb_states[i].st;
            break;
        }
    pthread_mutex_unlock(&mb_registry_lock);
    return st;
}

/* removes p; 1 if it was live (then the caller frees it) */
static int mb_state_unregister(const void *p) {
    size_t i;
    int found = 0;
    pthread_mutex_lock(&mb_registry_lock);
    for (i = mb_n_states; i-- > 0;)
        if (mb_states[i].st == p) {
            mb_states[i] = mb_states[--mb_n_states];
            found = 1;
            break;
        }
    pthread_mutex_unlock(&mb_registry_lock);
    return found;
}

/* frees every state the instance made */
static void mb_free_states_of(const Instance *owner) {
    size_t i;
    pthread_mutex_lock(&mb_registry_lock);
    for (i = mb_n_states; i-- > 0;)
        if (mb_states[i].owner == owner) {
            free(mb_states[i].st);
            mb_states[i] = mb_states[--mb_n_states];
        }
    pthread_mutex_unlock(&mb_registry_lock);
}

/* -------------------------------------------------------------------------- */
/* Logging and names                                                          */

/* FMI 3.0's name of the Co-Simulation state between communication points (FMI 2.0's front: stepComplete) */
#ifndef MB_STEP_MODE_NAME
#define MB_STEP_MODE_NAME "Step Mode"
#endif

static const char *mode_name(Mode m) {
    switch (m) {
    case ModeInstantiated: return "Instantiated";
    case ModeInitialization: return "Initialization Mode";
    case ModeEvent: return "Event Mode";
    case ModeContinuousTime: return "Continuous-Time Mode";
    case ModeStep: return MB_STEP_MODE_NAME;
    case ModeTerminated: return "Terminated";
    }
    return "an unknown mode";
}

static unsigned category_bit(const char *category) {
    int i;
    for (i = 0; i < MB_N_CATEGORIES; i++)
        if (strcmp(category, MB_CATEGORIES[i]) == 0) return 1u << i;
    return 0;
}

static void mb_log(Instance *s, int status, const char *category, const char *fmt, ...) {
    char buf[640];
    va_list ap;
    if (!s || !s->emit || !(s->log_on & category_bit(category))) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    s->emit(s, status, category, buf);
}

#define MB_FAIL(s, ...) (mb_log((s), MB_ERROR, "logStatusError", __VA_ARGS__), MB_ERROR)

/* switch categories on or off: all (n == 0) or the n named; an unknown name is an error */
static int mb_set_logging(Instance *s, int on, size_t n, const char *const categories[]) {
    size_t i;
    unsigned bits = 0;
    if (n == 0) bits = MB_LOG_ALL;
    for (i = 0; i < n; i++) {
        unsigned b = categories && categories[i] ? category_bit(categories[i]) : 0;
        if (!b)
            return MB_FAIL(s, "SetDebugLogging: no log category %s (this FMU has logEvents, logStatusWarning, "
                              "logStatusError)", categories && categories[i] ? categories[i] : "(null)");
        bits |= b;
    }
    s->log_on = on ? (s->log_on | bits) : (s->log_on & ~bits) | MB_LOG_ERROR;
    return MB_OK;
}

static const char *vr_kind(unsigned vr) {
    if (vr == VR_TIME) return "time";
    if (vr < VR_DX) return "a state";
    if (vr < VR_U) return "a state derivative";
    if (vr < VR_Y) return "an input";
    if (vr < VR_P) return "an output";
    return "a parameter";
}

static const char *kind_name(int cs) { return cs ? "Co-Simulation" : "Model Exchange"; }

/* "Event Mode, Continuous-Time Mode and Terminated": the modes of a mask, for messages */
static void mode_list(unsigned modes, char *buf, size_t size) {
    unsigned m, left = modes;
    size_t used = 0;
    buf[0] = '\0';
    for (m = ModeInstantiated; m <= ModeTerminated && used < size; m <<= 1) {
        if (!(modes & m)) continue;
        left &= ~m;
        used += (size_t)snprintf(buf + used, size - used, "%s%s", used == 0 ? "" : left ? ", " : " and ",
                                 mode_name((Mode)m));
    }
}

/* may fn be called in the instance's current mode?  me_modes and cs_modes: the modes the FMI
 * standard's state machine allows it in, for each interface kind (0: none); never: why, where the
 * instance's kind has none (NULL: it is the other kind's function) */
static int mb_check_mode(Instance *s, const char *fn, unsigned me_modes, unsigned cs_modes, const char *never) {
    unsigned allowed = s->cs ? cs_modes : me_modes;
    char list[160];
    if (s->mode & allowed) return MB_OK;
    if (!allowed) {
        if (never) return MB_FAIL(s, "%s: not allowed in %s: %s", fn, mode_name(s->mode), never);
        return MB_FAIL(s, "%s: not allowed in %s: a %s function, and this instance is %s", fn, mode_name(s->mode),
                       kind_name(!s->cs), kind_name(s->cs));
    }
    mode_list(allowed, list, sizeof list);
    return MB_FAIL(s, "%s: not allowed in %s (a %s instance may call it in %s)", fn, mode_name(s->mode),
                   kind_name(s->cs), list);
}

/* -------------------------------------------------------------------------- */
/* Creation, start values, evaluation                                         */

static void mb_free(void *p) {
    Instance *s = (Instance *)p;
    if (!mb_unregister(p)) return; /* not live: freed already, or never an instance */
    mb_free_states_of(s);
    free(s->name);
    free((void *)s->arg);
    free(s->res);
    free(s->iw);
    free(s->w);
    free(s);
}

static void mb_start_values(Instance *s) {
    int i;
    memset(s->v, 0, sizeof s->v);
    for (i = 0; i < MB_NX; i++) s->v[VR_X + i] = MB_X_START[i];
    for (i = 0; i < MB_NU; i++) s->v[VR_U + i] = MB_U_START[i];
    for (i = 0; i < MB_NP; i++) s->v[VR_P + i] = MB_P_START[i];
    s->dirty = 1;
}

#define MB_MAX_WORK(fn)                                                                                  \
    fn(&a2, &r2, &i2, &w2);                                                                              \
    if (a2 > n_arg) n_arg = a2;                                                                          \
    if (r2 > n_res) n_res = r2;                                                                          \
    if (i2 > n_iw) n_iw = i2;                                                                            \
    if (w2 > n_w) n_w = w2;

/* a new live instance (NULL when out of memory; the caller logs) */
static Instance *mb_new(const char *name, void *env, void *logger, mb_emit_fn emit, int logging_on, int cs) {
    Instance *s;
    casadi_int n_arg, n_res, n_iw, n_w, a2, r2, i2, w2;
    s = (Instance *)calloc(1, sizeof(Instance));
    if (!s) return NULL;
    s->env = env;
    s->logger = logger;
    s->emit = emit;
    s->log_on = logging_on ? MB_LOG_ALL : (MB_LOG_WARNING | MB_LOG_ERROR);
    s->cs = cs;
    s->name = (char *)malloc(strlen(name ? name : MB_MODEL_IDENTIFIER) + 1);
    if (s->name) strcpy(s->name, name ? name : MB_MODEL_IDENTIFIER);
    MB_ODE_WORK(&n_arg, &n_res, &n_iw, &n_w);
    MB_MAX_WORK(MB_OUT_WORK)
    MB_MAX_WORK(MB_FWD_WORK)
    MB_MAX_WORK(MB_ADJ_WORK)
    MB_MAX_WORK(MB_STEP_WORK)
    s->arg = (const double **)calloc((size_t)n_arg + 1, sizeof(double *));
    s->res = (double **)calloc((size_t)n_res + 1, sizeof(double *));
    s->iw = (casadi_int *)calloc((size_t)n_iw + 1, sizeof(casadi_int));
    s->w = (double *)calloc((size_t)n_w + 1, sizeof(double));
    if (!s->name || !s->arg || !s->res || !s->iw || !s->w || !mb_register(s)) {
        free(s->name);
        free((void *)s->arg);
        free(s->res);
        free(s->iw);
        free(s->w);
        free(s);
        return NULL;
    }
    s->mode = ModeInstantiated;
    mb_start_values(s);
    return s;
}

/* the point (t, x, u, p) as the first four arguments of every generated function */
static void point_args(Instance *s) {
    s->arg[0] = &s->v[VR_TIME];
    s->arg[1] = &s->v[VR_X];
    s->arg[2] = &s->v[VR_U];
    s->arg[3] = &s->v[VR_P];
}

/* in the initialization mode: the states that start from parameters, from their parameters */
static void mb_calculated_starts(Instance *s) {
    int i;
    if (s->mode != ModeInitialization) return;
    for (i = 0; i < MB_NX; i++)
        if (MB_X_FROM_P[i] >= 0 && s->v[VR_X + i] != s->v[VR_P + MB_X_FROM_P[i]]) {
            s->v[VR_X + i] = s->v[VR_P + MB_X_FROM_P[i]];
            s->dirty = 1;
        }
}

/* derivatives and outputs at the current point; a non-finite value is an error */
static int mb_update(Instance *s) {
    unsigned i;
    mb_calculated_starts(s);
    if (!s->dirty) return MB_OK;
    point_args(s);
    s->res[0] = &s->v[VR_DX];
    if (MB_ODE(s->arg, s->res, s->iw, s->w, 0))
        return MB_FAIL(s, "evaluating the derivatives failed at time %g", s->v[VR_TIME]);
    point_args(s);
    s->res[0] = &s->v[VR_Y];
    if (MB_OUT(s->arg, s->res, s->iw, s->w, 0))
        return MB_FAIL(s, "evaluating the outputs failed at time %g", s->v[VR_TIME]);
    for (i = VR_DX; i < VR_U; i++)
        if (!isfinite(s->v[i]))
            return MB_FAIL(s, "%s is %g at time %g: the model diverged (states, inputs or parameters out of "
                              "their range?)", MB_NAMES[i], s->v[i], s->v[VR_TIME]);
    for (i = VR_Y; i < VR_P; i++)
        if (!isfinite(s->v[i]))
            return MB_FAIL(s, "output %s is %g at time %g: the model diverged", MB_NAMES[i], s->v[i], s->v[VR_TIME]);
    s->dirty = 0;
    return MB_OK;
}

/* -------------------------------------------------------------------------- */
/* Float64 values                                                             */

static int is_computed(unsigned vr) { return (vr >= VR_DX && vr < VR_U) || (vr >= VR_Y && vr < VR_P); }

static int mb_get(Instance *s, const char *fn, const unsigned vrs[], size_t n, double values[]) {
    size_t i;
    if (n == 0) return MB_OK;
    if (!vrs || !values) return MB_FAIL(s, "%s: valueReferences or values is NULL", fn);
    for (i = 0; i < n; i++)
        if (vrs[i] >= VR_END)
            return MB_FAIL(s, "%s: no Float64 variable has value reference %u (valid: 0..%u)", fn, vrs[i], VR_END - 1u);
    mb_calculated_starts(s);
    for (i = 0; i < n; i++)
        if (is_computed(vrs[i])) {
            if (s->mode == ModeInstantiated)
                return MB_FAIL(s, "%s: value reference %u (%s) is %s, which has no value before the "
                                  "initialization mode", fn, vrs[i], MB_NAMES[vrs[i]], vr_kind(vrs[i]));
            if (mb_update(s) != MB_OK) return MB_ERROR;
            break;
        }
    for (i = 0; i < n; i++) values[i] = s->v[vrs[i]];
    return MB_OK;
}

/* may the variable with this value reference be set in the current mode? */
static int settable(Instance *s, unsigned vr) {
    Mode live = (Mode)(ModeInstantiated | ModeInitialization | ModeEvent | ModeContinuousTime | ModeStep);
    if (vr >= VR_X && vr < VR_DX && MB_X_FROM_P[vr - VR_X] >= 0)  /* calculated: from its parameter until then */
        return s->mode & (s->cs ? 0 : (ModeEvent | ModeContinuousTime));
    if (vr >= VR_X && vr < VR_DX) return s->mode & (s->cs ? (ModeInstantiated | ModeInitialization) : live);
    if (vr >= VR_U && vr < VR_Y) return s->mode & live;
    if (vr >= VR_P && vr < VR_END) return s->mode & (ModeInstantiated | ModeInitialization | ModeEvent | ModeStep);
    return 0;
}

static int mb_set(Instance *s, const char *fn, const unsigned vrs[], size_t n, const double values[]) {
    size_t i;
    if (n == 0) return MB_OK;
    if (!vrs || !values) return MB_FAIL(s, "%s: valueReferences or values is NULL", fn);
    for (i = 0; i < n; i++) {
        unsigned vr = vrs[i];
        if (vr >= VR_END)
            return MB_FAIL(s, "%s: no Float64 variable has value reference %u (valid: 0..%u)", fn, vr, VR_END - 1u);
        if (!settable(s, vr))
            return MB_FAIL(s, "%s: value reference %u (%s) is %s, which cannot be set in %s (parameters: not in "
                              "Continuous-Time Mode; Co-Simulation states: only before initialization ends; a state that "
                              "starts from a parameter: set the parameter; time: SetTime; derivatives and outputs: "
                              "never)",
                           fn, vr, MB_NAMES[vr], vr_kind(vr), mode_name(s->mode));
        if (!isfinite(values[i]))
            return MB_FAIL(s, "%s: %s %s set to %g; expected a finite number", fn, vr_kind(vr), MB_NAMES[vr], values[i]);
        if (!(values[i] >= MB_MIN[vr] && values[i] <= MB_MAX[vr]))
            return MB_FAIL(s, "%s: %s %s set to %.17g, outside its range [%g, %g] (modelDescription.xml min/max)",
                           fn, vr_kind(vr), MB_NAMES[vr], values[i], MB_MIN[vr], MB_MAX[vr]);
    }
    for (i = 0; i < n; i++) s->v[vrs[i]] = values[i];
    s->dirty = 1;
    return MB_OK;
}

static int mb_set_time(Instance *s, const char *fn, double t) {
    if (!isfinite(t)) return MB_FAIL(s, "%s: time %g is not finite", fn, t);
    s->v[VR_TIME] = t;
    s->dirty = 1;
    return MB_OK;
}

static int mb_set_states(Instance *s, const char *fn, const double x[], size_t n) {
    size_t i;
    if (n != MB_NX) return MB_FAIL(s, "%s: %zu states given, expected %d", fn, n, MB_NX);
    if (MB_NX > 0 && !x) return MB_FAIL(s, "%s: the states array is NULL", fn);
    for (i = 0; i < n; i++)
        if (!isfinite(x[i])) return MB_FAIL(s, "%s: state %s set to %g; expected a finite number", fn, MB_NAMES[VR_X + i], x[i]);
    for (i = 0; i < n; i++) s->v[VR_X + i] = x[i];
    s->dirty = 1;
    return MB_OK;
}

static int mb_get_block(Instance *s, const char *fn, unsigned vr0, double out[], size_t n, int compute) {
    size_t i;
    if (n != MB_NX) return MB_FAIL(s, "%s: array of %zu given, expected %d (the number of states)", fn, n, MB_NX);
    if (MB_NX > 0 && !out) return MB_FAIL(s, "%s: the array is NULL", fn);
    mb_calculated_starts(s);
    if (compute && mb_update(s) != MB_OK) return MB_ERROR;
    for (i = 0; i < n; i++) out[i] = s->v[vr0 + i];
    return MB_OK;
}

/* -------------------------------------------------------------------------- */
/* Partial derivatives                                                         */

static int is_known(unsigned vr) { return vr < VR_DX || (vr >= VR_U && vr < VR_Y) || (vr >= VR_P && vr < VR_END); }

static int check_derivative_args(Instance *s, const char *fn, const unsigned unknowns[], size_t nu,
                                 const unsigned knowns[], size_t nk, const double *seed, const double *sens) {
    size_t i;
    if ((nu && !unknowns) || (nk && !knowns) || ((nu || nk) && (!seed || !sens)))
        return MB_FAIL(s, "%s: a non-empty array argument is NULL", fn);
    for (i = 0; i < nu; i++)
        if (unknowns[i] >= VR_END || !is_computed(unknowns[i]))
            return MB_FAIL(s, "%s: value reference %u is not a state derivative or an output", fn, unknowns[i]);
    for (i = 0; i < nk; i++)
        if (knowns[i] >= VR_END || !is_known(knowns[i]))
            return MB_FAIL(s, "%s: value reference %u is not time, a state, an input or a parameter", fn, knowns[i]);
    return MB_OK;
}

/* sensitivity[i] = sum_j d unknown_i / d known_j seed[j]: one forward sweep */
static int mb_directional(Instance *s, const char *fn, const unsigned unknowns[], size_t nu, const unsigned knowns[],
                          size_t nk, const double seed[], double sensitivity[]) {
    size_t i;
    if (check_derivative_args(s, fn, unknowns, nu, knowns, nk, seed, sensitivity) != MB_OK) return MB_ERROR;
    memset(s->seed, 0, sizeof s->seed);
    for (i = 0; i < nk; i++) s->seed[knowns[i]] += seed[i];
    point_args(s);
    s->arg[4] = &s->seed[VR_TIME];
    s->arg[5] = &s->seed[VR_X];
    s->arg[6] = &s->seed[VR_U];
    s->arg[7] = &s->seed[VR_P];
    s->res[0] = &s->sens[VR_DX];
    s->res[1] = &s->sens[VR_Y];
    if (MB_FWD(s->arg, s->res, s->iw, s->w, 0)) return MB_FAIL(s, "%s: evaluation failed at time %g", fn, s->v[VR_TIME]);
    for (i = 0; i < nu; i++) sensitivity[i] = s->sens[unknowns[i]];
    return MB_OK;
}

/* sensitivity[j] = sum_i seed[i] d unknown_i / d known_j: one reverse sweep */
static int mb_adjoint(Instance *s, const char *fn, const unsigned unknowns[], size_t nu, const unsigned knowns[],
                      size_t nk, const double seed[], double sensitivity[]) {
    size_t i;
    if (check_derivative_args(s, fn, unknowns, nu, knowns, nk, seed, sensitivity) != MB_OK) return MB_ERROR;
    memset(s->seed, 0, sizeof s->seed);
    for (i = 0; i < nu; i++) s->seed[unknowns[i]] += seed[i];
    point_args(s);
    s->arg[4] = &s->seed[VR_DX];
    s->arg[5] = &s->seed[VR_Y];
    s->res[0] = &s->sens[VR_TIME];
    s->res[1] = &s->sens[VR_X];
    s->res[2] = &s->sens[VR_U];
    s->res[3] = &s->sens[VR_P];
    if (MB_ADJ(s->arg, s->res, s->iw, s->w, 0)) return MB_FAIL(s, "%s: evaluation failed at time %g", fn, s->v[VR_TIME]);
    for (i = 0; i < nk; i++) sensitivity[i] = s->sens[knowns[i]];
    return MB_OK;
}

/* -------------------------------------------------------------------------- */
/* Co-Simulation: the diagram's fixed-step method over one communication step  */

/* the most diagram steps one communication step may take (the count is a long: 32 bits on some platforms) */
#define MB_MAX_STEPS 2147483647L

static int mb_do_step(Instance *s, const char *fn, double t, double h) {
    double end, q, rest;
    long k, n;
    if (!isfinite(t) || !isfinite(h) || !(h > 0))
        return MB_FAIL(s, "%s: communication point %g and step size %g: expected finite numbers, the step > 0", fn, t, h);
    if (fabs(t - s->v[VR_TIME]) > 1e-9 * (1.0 + fabs(t)))
        return MB_FAIL(s, "%s: the communication point %.17g is not the FMU's time %.17g", fn, t, s->v[VR_TIME]);
    end = t + h;
    if (!(end > t))
        return MB_FAIL(s, "%s: the step size %g does not advance time from %.17g (t + h rounds to t: the doubles near "
                          "it are %g apart)", fn, h, t, nextafter(t, INFINITY) - t);
    /* whole steps of MB_DT (a step within 1e-9 of a multiple of it is that multiple), then what is left */
    q = floor(h / MB_DT + 1e-9);
    if (!(q <= (double)MB_MAX_STEPS))
        return MB_FAIL(s, "%s: a communication step of %g is %.3g steps of the diagram's %s at %g, and one call takes "
                          "at most %ld of them (a communication step of at most %g): take shorter communication steps",
                       fn, h, h / MB_DT, MB_METHOD, MB_DT, MB_MAX_STEPS, (double)MB_MAX_STEPS * MB_DT);
    n = (long)q;
    rest = h - q * MB_DT; /* from h, not from end - t: exact however large t is */
    for (k = 0; k <= n; k++) {
        /* steps of MB_DT from t (times t + k MB_DT, as the native rollout's grid), then the rest */
        double dt = k < n ? MB_DT : rest;
        if (k == n && !(rest > 1e-9 * MB_DT || n == 0)) break;
        s->v[VR_TIME] = t + (double)k * MB_DT;
        point_args(s);
        s->arg[4] = &dt;
        s->res[0] = s->x_tmp;
        if (MB_STEP(s->arg, s->res, s->iw, s->w, 0))
            return MB_FAIL(s, "%s: the %s step failed at time %g", fn, MB_METHOD, s->v[VR_TIME]);
        memcpy(&s->v[VR_X], s->x_tmp, sizeof(double) * MB_NX);
    }
    s->v[VR_TIME] = end;
    s->dirty = 1;
    return mb_update(s);
}

/* -------------------------------------------------------------------------- */
/* FMU state (MbState, the registry of live states above)                      */

/* "time", "state net.x[0]", "input I", "parameter net.T[0]" (the variables an FMU state holds) */
static void describe_vr(unsigned vr, char *buf, size_t size) {
    const char *kind = vr < VR_DX ? "state" : vr >= VR_U && vr < VR_Y ? "input" : "parameter";
    if (vr == VR_TIME) snprintf(buf, size, "time");
    else snprintf(buf, size, "%s %s", kind, MB_NAMES[vr]);
}

/* could this instance be in the snapshot st?  Checked as the values set are (finite, inside [min, max]),
 * with a mode this FMU has and the instance's own interface kind; one logged message and MB_ERROR if not */
static int mb_check_snapshot(Instance *s, const char *fn, const MbState *st) {
    unsigned i, mode = (unsigned)st->mode;
    char what[200];
    if (st->magic != MB_STATE_MAGIC || st->n != VR_END)
        return MB_FAIL(s, "%s: the state was not made by this FMU (%u values, this FMU has %u)", fn, st->n, VR_END);
    if (st->cs != 0 && st->cs != 1)
        return MB_FAIL(s, "%s: the state's interface kind %d is neither Model Exchange (0) nor Co-Simulation (1)", fn,
                       st->cs);
    if (st->cs != s->cs)
        return MB_FAIL(s, "%s: the state is of a %s instance, and this instance is %s: a state is set into an instance "
                          "of the kind that made it", fn, kind_name(st->cs), kind_name(s->cs));
    if (!(mode & (s->cs ? MB_CS_MODES : MB_ME_MODES)) || (mode & (mode - 1u)))
        return MB_FAIL(s, "%s: the state's mode %d is none of the modes of this FMU's %s", fn, st->mode, kind_name(s->cs));
    for (i = 0; i < VR_END; i++) {
        if (is_computed(i)) continue; /* derivatives and outputs are computed again from the rest */
        if (!isfinite(st->v[i])) {
            describe_vr(i, what, sizeof what);
            return MB_FAIL(s, "%s: the state's %s is %g; expected a finite number", fn, what, st->v[i]);
        }
        if (!(st->v[i] >= MB_MIN[i] && st->v[i] <= MB_MAX[i])) {
            describe_vr(i, what, sizeof what);
            return MB_FAIL(s, "%s: the state's %s is %.17g, outside its range [%g, %g] (modelDescription.xml min/max)",
                           fn, what, st->v[i], MB_MIN[i], MB_MAX[i]);
        }
    }
    return MB_OK;
}

#define MB_NOT_LIVE "is not a live state of this FMU (freed already, made by an instance since freed, or never one)"

static int mb_get_state(Instance *s, const char *fn, void **state) {
    MbState *st;
    if (!state) return MB_FAIL(s, "%s: the state pointer is NULL", fn);
    if (*state) {
        st = mb_state_live(*state);
        if (!st) return MB_FAIL(s, "%s: the state to overwrite " MB_NOT_LIVE "; pass NULL for a new one", fn);
    } else {
        st = (MbState *)calloc(1, sizeof(MbState));
        if (!st) return MB_FAIL(s, "%s: out of memory", fn);
        if (!mb_state_register(st, s)) {
            free(st);
            return MB_FAIL(s, "%s: out of memory", fn);
        }
    }
    st->magic = MB_STATE_MAGIC;
    st->n = VR_END;
    st->mode = (int)s->mode;
    st->cs = s->cs;
    memcpy(st->v, s->v, sizeof s->v);
    *state = st;
    return MB_OK;
}

static int mb_set_state(Instance *s, const char *fn, const void *state) {
    const MbState *st = mb_state_live(state);
    if (!st) return MB_FAIL(s, "%s: the state given " MB_NOT_LIVE, fn);
    if (mb_check_snapshot(s, fn, st) != MB_OK) return MB_ERROR;
    memcpy(s->v, st->v, sizeof s->v);
    s->mode = (Mode)st->mode;
    s->dirty = 1;
    return MB_OK;
}

static int mb_free_state(Instance *s, const char *fn, void **state) {
    if (!state) return MB_FAIL(s, "%s: the state pointer is NULL", fn);
    if (*state) {
        if (!mb_state_unregister(*state)) return MB_FAIL(s, "%s: the state given " MB_NOT_LIVE, fn);
        free(*state);
    }
    *state = NULL;
    return MB_OK;
}

/* serialized: the MbState bytes, then the instantiation token (so that another FMU's bytes are refused) */
static size_t mb_state_size(void) { return sizeof(MbState) + strlen(MB_TOKEN); }

static int mb_serialized_size(Instance *s, const char *fn, const void *state, size_t *size) {
    if (!mb_state_live(state)) return MB_FAIL(s, "%s: the state given " MB_NOT_LIVE, fn);
    if (!size) return MB_FAIL(s, "%s: size is NULL", fn);
    *size = mb_state_size();
    return MB_OK;
}

static int mb_serialize(Instance *s, const char *fn, const void *state, unsigned char out[], size_t size) {
    const MbState *st = mb_state_live(state);
    if (!st) return MB_FAIL(s, "%s: the state given " MB_NOT_LIVE, fn);
    if (!out || size != mb_state_size())
        return MB_FAIL(s, "%s: buffer of %zu bytes given, expected %zu", fn, size, mb_state_size());
    memcpy(out, st, sizeof(MbState));
    memcpy(out + sizeof(MbState), MB_TOKEN, strlen(MB_TOKEN));
    return MB_OK;
}

static int mb_deserialize(Instance *s, const char *fn, const unsigned char in[], size_t size, void **state) {
    MbState tmp, *st;
    if (!in || !state || size != mb_state_size())
        return MB_FAIL(s, "%s: %zu bytes given, expected %zu (a state serialized by this FMU)", fn, size, mb_state_size());
    memcpy(&tmp, in, sizeof tmp);
    if (tmp.magic != MB_STATE_MAGIC || tmp.n != VR_END || memcmp(in + sizeof(MbState), MB_TOKEN, strlen(MB_TOKEN)) != 0)
        return MB_FAIL(s, "%s: the bytes were not serialized by this FMU", fn);
    if (mb_check_snapshot(s, fn, &tmp) != MB_OK) return MB_ERROR;
    if (*state) {
        st = mb_state_live(*state);
        if (!st) return MB_FAIL(s, "%s: the state to overwrite " MB_NOT_LIVE "; pass NULL for a new one", fn);
    } else {
        st = (MbState *)calloc(1, sizeof(MbState));
        if (!st) return MB_FAIL(s, "%s: out of memory", fn);
        if (!mb_state_register(st, s)) {
            free(st);
            return MB_FAIL(s, "%s: out of memory", fn);
        }
    }
    memcpy(st, &tmp, sizeof tmp);
    *state = st;
    return MB_OK;
}

#endif
