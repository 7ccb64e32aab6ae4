/* FMI 3.0 Model Exchange wrapper around CasADi-generated model functions.
 *
 * Written by motorblocks (fmus/c/fmi3_model.c); the model-specific part is
 * in model_config.h (sizes, start values, the names of the generated
 * functions) and in the CasADi-generated source it includes.
 *
 * Value references index one flat array per instance:
 *
 *     0                time
 *     VR_X  .. +NX     continuous states            (settable in every mode but Terminated)
 *     VR_DX .. +NX     their derivatives             (computed)
 *     VR_U  .. +NU     inputs                        (settable in every mode but Terminated)
 *     VR_Y  .. +NY     outputs                       (computed)
 *     VR_P  .. +NP     tunable parameters            (settable in Instantiated, Initialization
 *                                                     and Event Mode)
 *
 * Directional and adjoint derivatives are one CasADi forward (J v) or
 * reverse (J^T w) sweep of [der(x); y] with respect to [time; x; u; p], with
 * the seed and the result held in arrays indexed by value reference too.
 *
 * Every call checks its instance, its mode and its value references and
 * returns fmi3Error with a logged message when one is wrong.  Only the
 * fmi3* functions are exported (compile with -fvisibility=hidden).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model_config.h"

#define VR_TIME 0u
#define VR_X (1u)
#define VR_DX (VR_X + MB_NX)
#define VR_U (VR_DX + MB_NX)
#define VR_Y (VR_U + MB_NU)
#define VR_P (VR_Y + MB_NY)
#define VR_END (VR_P + MB_NP)

#define MB_MAGIC 0x6d6f7462u /* "motb": marks a live instance */

typedef enum {
    ModeInstantiated = 1,
    ModeInitialization = 2,
    ModeEvent = 4,
    ModeContinuousTime = 8,
    ModeTerminated = 16
} Mode;

typedef struct {
    unsigned magic;
    char *name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging_on;
    Mode mode;
    int dirty; /* derivatives and outputs need recomputing */
    double v[VR_END];
    double seed[VR_END]; /* seeds of directional / adjoint derivatives, by value reference */
    double sens[VR_END]; /* their results, by value reference */
    /* work memory of the CasADi functions */
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
} Instance;

static const char *mode_name(Mode m) {
    switch (m) {
    case ModeInstantiated: return "Instantiated";
    case ModeInitialization: return "Initialization Mode";
    case ModeEvent: return "Event Mode";
    case ModeContinuousTime: return "Continuous-Time Mode";
    case ModeTerminated: return "Terminated";
    }
    return "an unknown mode";
}

static void logf_(Instance *s, fmi3Status status, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!s || !s->log) return;
    if (status == fmi3OK && !s->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    s->log(s->env, status, category, buf);
}

#define ERROR(s, ...) (logf_((s), fmi3Error, "logStatusError", __VA_ARGS__), fmi3Error)

/* a live instance, or NULL (a null or freed pointer) */
static Instance *inst(fmi3Instance instance) {
    Instance *s = (Instance *)instance;
    if (!s || s->magic != MB_MAGIC) return NULL;
    return s;
}

#define GET_INSTANCE(fn, allowed)                                                            \
    Instance *s = inst(instance);                                                            \
    if (!s) return fmi3Error;                                                                \
    if (!(s->mode & (allowed)))                                                              \
        return ERROR(s, fn ": not allowed in %s", mode_name(s->mode));

#define ANY_MODE (ModeInstantiated | ModeInitialization | ModeEvent | ModeContinuousTime | ModeTerminated)
#define RUNNING (ModeInitialization | ModeEvent | ModeContinuousTime | ModeTerminated)

static void set_start_values(Instance *s) {
    int i;
    memset(s->v, 0, sizeof s->v);
    for (i = 0; i < MB_NX; i++) s->v[VR_X + i] = MB_X_START[i];
    for (i = 0; i < MB_NU; i++) s->v[VR_U + i] = MB_U_START[i];
    for (i = 0; i < MB_NP; i++) s->v[VR_P + i] = MB_P_START[i];
    s->dirty = 1;
}

/* evaluate derivatives and outputs from time, states, inputs and parameters */
/* the point (t, x, u, p) as the first four arguments of every generated function */
static void point_args(Instance *s) {
    s->arg[0] = &s->v[VR_TIME];
    s->arg[1] = &s->v[VR_X];
    s->arg[2] = &s->v[VR_U];
    s->arg[3] = &s->v[VR_P];
}

static fmi3Status update(Instance *s) {
    int i;
    if (!s->dirty) return fmi3OK;
    point_args(s);
    s->res[0] = &s->v[VR_DX];
    if (MB_ODE(s->arg, s->res, s->iw, s->w, 0))
        return ERROR(s, "evaluating the derivatives failed at time %g", s->v[VR_TIME]);
    point_args(s);
    s->res[0] = &s->v[VR_Y];
    if (MB_OUT(s->arg, s->res, s->iw, s->w, 0))
        return ERROR(s, "evaluating the outputs failed at time %g", s->v[VR_TIME]);
    for (i = 0; i < MB_NX; i++)
        if (!isfinite(s->v[VR_DX + i]))
            logf_(s, fmi3Warning, "logStatusWarning", "der of state %d is not finite at time %g", i,
                  s->v[VR_TIME]);
    s->dirty = 0;
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Inquire version numbers and set debug logging                             */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance *s = inst(instance);
    (void)nCategories;
    (void)categories;
    if (!s) return fmi3Error;
    s->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Creation and destruction                                                   */

static void free_instance(Instance *s) {
    if (!s) return;
    s->magic = 0;
    free(s->name);
    free((void *)s->arg);
    free(s->res);
    free(s->iw);
    free(s->w);
    free(s);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    Instance tmp, *s;
    casadi_int n_arg, n_res, n_iw, n_w, a2, r2, i2, w2;
    (void)resourcePath;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    tmp.env = instanceEnvironment;
    tmp.log = logMessage;
    tmp.magic = MB_MAGIC;
    if (!instantiationToken || strcmp(instantiationToken, MB_TOKEN) != 0) {
        logf_(&tmp, fmi3Error, "logStatusError",
              "fmi3InstantiateModelExchange: instantiationToken %s does not match %s (is the "
              "modelDescription.xml from another FMU?)",
              instantiationToken ? instantiationToken : "(null)", MB_TOKEN);
        return NULL;
    }
    s = (Instance *)calloc(1, sizeof(Instance));
    if (!s) return NULL;
    *s = tmp;
    s->logging_on = loggingOn ? 1 : 0;
    s->name = (char *)malloc(strlen(instanceName ? instanceName : MB_MODEL_IDENTIFIER) + 1);
    if (s->name) strcpy(s->name, instanceName ? instanceName : MB_MODEL_IDENTIFIER);
    MB_ODE_WORK(&n_arg, &n_res, &n_iw, &n_w);
#define MAX_WORK(fn)                                                                                     \
    fn(&a2, &r2, &i2, &w2);                                                                              \
    if (a2 > n_arg) n_arg = a2;                                                                          \
    if (r2 > n_res) n_res = r2;                                                                          \
    if (i2 > n_iw) n_iw = i2;                                                                            \
    if (w2 > n_w) n_w = w2;
    MAX_WORK(MB_OUT_WORK)
    MAX_WORK(MB_FWD_WORK)
    MAX_WORK(MB_ADJ_WORK)
#undef MAX_WORK
    s->arg = (const double **)calloc((size_t)n_arg + 1, sizeof(double *));
    s->res = (double **)calloc((size_t)n_res + 1, sizeof(double *));
    s->iw = (casadi_int *)calloc((size_t)n_iw + 1, sizeof(casadi_int));
    s->w = (double *)calloc((size_t)n_w + 1, sizeof(double));
    if (!s->name || !s->arg || !s->res || !s->iw || !s->w) {
        logf_(s, fmi3Error, "logStatusError", "fmi3InstantiateModelExchange: out of memory");
        free_instance(s);
        return NULL;
    }
    s->mode = ModeInstantiated;
    set_start_values(s);
    logf_(s, fmi3OK, "logEvents", "instantiated %s", s->name);
    return (fmi3Instance)s;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)eventModeUsed; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateCoSimulation: this FMU supports Model Exchange only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports Model Exchange only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free_instance(inst(instance)); }

/* -------------------------------------------------------------------------- */
/* Initialization, events, termination, reset                                 */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    GET_INSTANCE("fmi3EnterInitializationMode", ModeInstantiated);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!isfinite(startTime)) return ERROR(s, "fmi3EnterInitializationMode: startTime %g is not finite", startTime);
    s->v[VR_TIME] = startTime;
    s->dirty = 1;
    s->mode = ModeInitialization;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    GET_INSTANCE("fmi3ExitInitializationMode", ModeInitialization);
    if (update(s) != fmi3OK) return fmi3Error;
    s->mode = ModeEvent;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    GET_INSTANCE("fmi3EnterEventMode", ModeContinuousTime | ModeEvent);
    s->mode = ModeEvent;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    GET_INSTANCE("fmi3Terminate", ModeInitialization | ModeEvent | ModeContinuousTime);
    s->mode = ModeTerminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    GET_INSTANCE("fmi3Reset", ANY_MODE);
    set_start_values(s);
    s->mode = ModeInstantiated;
    return fmi3OK;
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    GET_INSTANCE("fmi3EvaluateDiscreteStates", ModeEvent);
    return fmi3OK; /* there are no discrete states */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    GET_INSTANCE("fmi3UpdateDiscreteStates", ModeEvent);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Model Exchange                                                             */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    GET_INSTANCE("fmi3EnterContinuousTimeMode", ModeEvent);
    s->mode = ModeContinuousTime;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    GET_INSTANCE("fmi3CompletedIntegratorStep", ModeContinuousTime);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return ERROR(s, "fmi3CompletedIntegratorStep: enterEventMode and terminateSimulation must not be NULL");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    GET_INSTANCE("fmi3SetTime", ModeEvent | ModeContinuousTime);
    if (!isfinite(time)) return ERROR(s, "fmi3SetTime: time %g is not finite", time);
    s->v[VR_TIME] = time;
    s->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    size_t i;
    GET_INSTANCE("fmi3SetContinuousStates", ModeContinuousTime);
    if (nContinuousStates != MB_NX)
        return ERROR(s, "fmi3SetContinuousStates: nContinuousStates is %zu, expected %d", nContinuousStates, MB_NX);
    if (MB_NX > 0 && !continuousStates) return ERROR(s, "fmi3SetContinuousStates: continuousStates is NULL");
    for (i = 0; i < nContinuousStates; i++) s->v[VR_X + i] = continuousStates[i];
    s->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    size_t i;
    GET_INSTANCE("fmi3GetContinuousStates", RUNNING);
    if (nContinuousStates != MB_NX)
        return ERROR(s, "fmi3GetContinuousStates: nContinuousStates is %zu, expected %d", nContinuousStates, MB_NX);
    if (MB_NX > 0 && !continuousStates) return ERROR(s, "fmi3GetContinuousStates: continuousStates is NULL");
    for (i = 0; i < nContinuousStates; i++) continuousStates[i] = s->v[VR_X + i];
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    size_t i;
    GET_INSTANCE("fmi3GetContinuousStateDerivatives", RUNNING);
    if (nContinuousStates != MB_NX)
        return ERROR(s, "fmi3GetContinuousStateDerivatives: nContinuousStates is %zu, expected %d",
                     nContinuousStates, MB_NX);
    if (MB_NX > 0 && !derivatives) return ERROR(s, "fmi3GetContinuousStateDerivatives: derivatives is NULL");
    if (update(s) != fmi3OK) return fmi3Error;
    for (i = 0; i < nContinuousStates; i++) derivatives[i] = s->v[VR_DX + i];
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    GET_INSTANCE("fmi3GetEventIndicators", RUNNING);
    (void)eventIndicators;
    if (nEventIndicators != 0)
        return ERROR(s, "fmi3GetEventIndicators: nEventIndicators is %zu, expected 0", nEventIndicators);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    size_t i;
    GET_INSTANCE("fmi3GetNominalsOfContinuousStates", RUNNING);
    if (nContinuousStates != MB_NX)
        return ERROR(s, "fmi3GetNominalsOfContinuousStates: nContinuousStates is %zu, expected %d",
                     nContinuousStates, MB_NX);
    if (MB_NX > 0 && !nominals) return ERROR(s, "fmi3GetNominalsOfContinuousStates: nominals is NULL");
    for (i = 0; i < nContinuousStates; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    GET_INSTANCE("fmi3GetNumberOfEventIndicators", ANY_MODE);
    if (!nEventIndicators) return ERROR(s, "fmi3GetNumberOfEventIndicators: nEventIndicators is NULL");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    GET_INSTANCE("fmi3GetNumberOfContinuousStates", ANY_MODE);
    if (!nContinuousStates) return ERROR(s, "fmi3GetNumberOfContinuousStates: nContinuousStates is NULL");
    *nContinuousStates = MB_NX;
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Float64 variables                                                          */

static const char *vr_kind(fmi3ValueReference vr) {
    if (vr == VR_TIME) return "time";
    if (vr < VR_DX) return "a state";
    if (vr < VR_U) return "a state derivative";
    if (vr < VR_Y) return "an input";
    if (vr < VR_P) return "an output";
    return "a parameter";
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    size_t i;
    GET_INSTANCE("fmi3GetFloat64", ANY_MODE);
    if (nValues != nValueReferences)
        return ERROR(s, "fmi3GetFloat64: nValues is %zu, expected %zu (all variables are scalars)", nValues,
                     nValueReferences);
    if (nValueReferences == 0) return fmi3OK;
    if (!valueReferences || !values) return ERROR(s, "fmi3GetFloat64: valueReferences or values is NULL");
    for (i = 0; i < nValueReferences; i++)
        if (valueReferences[i] >= VR_END)
            return ERROR(s, "fmi3GetFloat64: no Float64 variable has value reference %u (valid: 0..%u)",
                         valueReferences[i], VR_END - 1u);
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if ((vr >= VR_DX && vr < VR_U) || (vr >= VR_Y && vr < VR_P)) {
            if (s->mode == ModeInstantiated)
                return ERROR(s, "fmi3GetFloat64: value reference %u is %s, which has no value before "
                                "fmi3EnterInitializationMode", vr, vr_kind(vr));
            if (update(s) != fmi3OK) return fmi3Error;
            break;
        }
    }
    for (i = 0; i < nValueReferences; i++) values[i] = s->v[valueReferences[i]];
    return fmi3OK;
}

/* may the variable with this value reference be set in the current mode? */
static int settable(Instance *s, fmi3ValueReference vr) {
    /* FMI 3.0.2: continuous-time states may be set with fmi3SetFloat64 in every mode but Terminated */
    if (vr >= VR_X && vr < VR_DX) return s->mode & (ModeInstantiated | ModeInitialization | ModeEvent | ModeContinuousTime);
    if (vr >= VR_U && vr < VR_Y) return s->mode & (ModeInstantiated | ModeInitialization | ModeEvent | ModeContinuousTime);
    if (vr >= VR_P && vr < VR_END) return s->mode & (ModeInstantiated | ModeInitialization | ModeEvent);
    return 0;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    size_t i;
    GET_INSTANCE("fmi3SetFloat64", ModeInstantiated | ModeInitialization | ModeEvent | ModeContinuousTime);
    if (nValues != nValueReferences)
        return ERROR(s, "fmi3SetFloat64: nValues is %zu, expected %zu (all variables are scalars)", nValues,
                     nValueReferences);
    if (nValueReferences == 0) return fmi3OK;
    if (!valueReferences || !values) return ERROR(s, "fmi3SetFloat64: valueReferences or values is NULL");
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (vr >= VR_END)
            return ERROR(s, "fmi3SetFloat64: no Float64 variable has value reference %u (valid: 0..%u)", vr,
                         VR_END - 1u);
        if (!settable(s, vr))
            return ERROR(s,
                         "fmi3SetFloat64: value reference %u is %s, which cannot be set in %s (parameters: "
                         "not in Continuous-Time Mode, enter Event Mode first; time: use fmi3SetTime; "
                         "derivatives and outputs: never)",
                         vr, vr_kind(vr), mode_name(s->mode));
    }
    for (i = 0; i < nValueReferences; i++) s->v[valueReferences[i]] = values[i];
    s->dirty = 1;
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Partial derivatives                                                         */

static int is_unknown(fmi3ValueReference vr) { return (vr >= VR_DX && vr < VR_U) || (vr >= VR_Y && vr < VR_P); }
static int is_known(fmi3ValueReference vr) { return vr < VR_DX || (vr >= VR_U && vr < VR_Y) || (vr >= VR_P && vr < VR_END); }

static fmi3Status check_derivative_args(Instance *s, const char *fn, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity, size_t want_seed, size_t want_sens) {
    size_t i;
    if (nSeed != want_seed || nSensitivity != want_sens)
        return ERROR(s, "%s: nSeed is %zu and nSensitivity %zu, expected %zu and %zu", fn, nSeed, nSensitivity,
                     want_seed, want_sens);
    if ((nUnknowns && !unknowns) || (nKnowns && !knowns) || (nSeed && !seed) || (nSensitivity && !sensitivity))
        return ERROR(s, "%s: a non-empty array argument is NULL", fn);
    for (i = 0; i < nUnknowns; i++)
        if (unknowns[i] >= VR_END || !is_unknown(unknowns[i]))
            return ERROR(s, "%s: value reference %u is not a state derivative or an output", fn, unknowns[i]);
    for (i = 0; i < nKnowns; i++)
        if (knowns[i] >= VR_END || !is_known(knowns[i]))
            return ERROR(s, "%s: value reference %u is not time, a state, an input or a parameter", fn, knowns[i]);
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    size_t i;
    GET_INSTANCE("fmi3GetDirectionalDerivative", RUNNING);
    if (check_derivative_args(s, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, nSeed,
                              sensitivity, nSensitivity, nKnowns, nUnknowns) != fmi3OK)
        return fmi3Error;
    memset(s->seed, 0, sizeof s->seed);
    for (i = 0; i < nKnowns; i++) s->seed[knowns[i]] += seed[i];
    point_args(s);
    s->arg[4] = &s->seed[VR_TIME];
    s->arg[5] = &s->seed[VR_X];
    s->arg[6] = &s->seed[VR_U];
    s->arg[7] = &s->seed[VR_P];
    s->res[0] = &s->sens[VR_DX];
    s->res[1] = &s->sens[VR_Y];
    if (MB_FWD(s->arg, s->res, s->iw, s->w, 0))
        return ERROR(s, "fmi3GetDirectionalDerivative: evaluation failed at time %g", s->v[VR_TIME]);
    for (i = 0; i < nUnknowns; i++) sensitivity[i] = s->sens[unknowns[i]];
    return fmi3OK;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    size_t i;
    GET_INSTANCE("fmi3GetAdjointDerivative", RUNNING);
    if (check_derivative_args(s, "fmi3GetAdjointDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, nSeed,
                              sensitivity, nSensitivity, nUnknowns, nKnowns) != fmi3OK)
        return fmi3Error;
    memset(s->seed, 0, sizeof s->seed);
    for (i = 0; i < nUnknowns; i++) s->seed[unknowns[i]] += seed[i];
    point_args(s);
    s->arg[4] = &s->seed[VR_DX];
    s->arg[5] = &s->seed[VR_Y];
    s->res[0] = &s->sens[VR_TIME];
    s->res[1] = &s->sens[VR_X];
    s->res[2] = &s->sens[VR_U];
    s->res[3] = &s->sens[VR_P];
    if (MB_ADJ(s->arg, s->res, s->iw, s->w, 0))
        return ERROR(s, "fmi3GetAdjointDerivative: evaluation failed at time %g", s->v[VR_TIME]);
    for (i = 0; i < nKnowns; i++) sensitivity[i] = s->sens[knowns[i]];
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Other variable types: this FMU has none                                    */

#define NO_SUCH_TYPE(T, CT, CONST)                                                                       \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],             \
                          size_t nValueReferences, CT values[], size_t nValues) {                         \
        GET_INSTANCE("fmi3Get" #T, RUNNING);                                                             \
        (void)values; (void)nValues;                                                                     \
        if (nValueReferences == 0) return fmi3OK;                                                        \
        return ERROR(s, "fmi3Get" #T ": no " #T " variable has value reference %u (this FMU has only "   \
                        "Float64 variables)", valueReferences ? valueReferences[0] : 0u);                \
    }                                                                                                    \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],             \
                          size_t nValueReferences, CONST CT values[], size_t nValues) {                   \
        GET_INSTANCE("fmi3Set" #T, ANY_MODE);                                                            \
        (void)values; (void)nValues;                                                                     \
        if (nValueReferences == 0) return fmi3OK;                                                        \
        return ERROR(s, "fmi3Set" #T ": no " #T " variable has value reference %u (this FMU has only "   \
                        "Float64 variables)", valueReferences ? valueReferences[0] : 0u);                \
    }

NO_SUCH_TYPE(Float32, fmi3Float32, const)
NO_SUCH_TYPE(Int8, fmi3Int8, const)
NO_SUCH_TYPE(UInt8, fmi3UInt8, const)
NO_SUCH_TYPE(Int16, fmi3Int16, const)
NO_SUCH_TYPE(UInt16, fmi3UInt16, const)
NO_SUCH_TYPE(Int32, fmi3Int32, const)
NO_SUCH_TYPE(UInt32, fmi3UInt32, const)
NO_SUCH_TYPE(Int64, fmi3Int64, const)
NO_SUCH_TYPE(UInt64, fmi3UInt64, const)
NO_SUCH_TYPE(Boolean, fmi3Boolean, const)
NO_SUCH_TYPE(String, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    GET_INSTANCE("fmi3GetBinary", RUNNING);
    (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return ERROR(s, "fmi3GetBinary: no Binary variable has value reference %u", valueReferences ? valueReferences[0] : 0u);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    GET_INSTANCE("fmi3SetBinary", ANY_MODE);
    (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return ERROR(s, "fmi3SetBinary: no Binary variable has value reference %u", valueReferences ? valueReferences[0] : 0u);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    GET_INSTANCE("fmi3GetClock", ANY_MODE);
    (void)values;
    if (nValueReferences == 0) return fmi3OK;
    return ERROR(s, "fmi3GetClock: no Clock variable has value reference %u", valueReferences ? valueReferences[0] : 0u);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    GET_INSTANCE("fmi3SetClock", ANY_MODE);
    (void)values;
    if (nValueReferences == 0) return fmi3OK;
    return ERROR(s, "fmi3SetClock: no Clock variable has value reference %u", valueReferences ? valueReferences[0] : 0u);
}

/* -------------------------------------------------------------------------- */
/* Unsupported capabilities (the modelDescription.xml does not claim them)    */

#define UNSUPPORTED(fn, what)                                                                            \
    {                                                                                                    \
        Instance *s = inst(instance);                                                                    \
        if (!s) return fmi3Error;                                                                        \
        return ERROR(s, fn ": not supported by this FMU (" what ")");                                    \
    }

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies", "read the dependencies from modelDescription.xml")

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
    UNSUPPORTED("fmi3GetVariableDependencies", "read the dependencies from modelDescription.xml")

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
    UNSUPPORTED("fmi3GetFMUState", "canGetAndSetFMUState is false")
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
    UNSUPPORTED("fmi3SetFMUState", "canGetAndSetFMUState is false")
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
    UNSUPPORTED("fmi3FreeFMUState", "canGetAndSetFMUState is false")
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
    UNSUPPORTED("fmi3SerializedFMUStateSize", "canSerializeFMUState is false")
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
    UNSUPPORTED("fmi3SerializeFMUState", "canSerializeFMUState is false")
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
    UNSUPPORTED("fmi3DeserializeFMUState", "canSerializeFMUState is false")


fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
    UNSUPPORTED("fmi3EnterConfigurationMode", "there are no structural parameters")
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
    UNSUPPORTED("fmi3ExitConfigurationMode", "there are no structural parameters")

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
    UNSUPPORTED("fmi3GetIntervalDecimal", "there are no clocks")
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
    UNSUPPORTED("fmi3GetIntervalFraction", "there are no clocks")
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
    UNSUPPORTED("fmi3GetShiftDecimal", "there are no clocks")
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3GetShiftFraction", "there are no clocks")
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
    UNSUPPORTED("fmi3SetIntervalDecimal", "there are no clocks")
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3SetIntervalFraction", "there are no clocks")
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
    UNSUPPORTED("fmi3SetShiftDecimal", "there are no clocks")
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3SetShiftFraction", "there are no clocks")

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
    UNSUPPORTED("fmi3EnterStepMode", "Model Exchange only")
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
    UNSUPPORTED("fmi3GetOutputDerivatives", "Model Exchange only")
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
    UNSUPPORTED("fmi3DoStep", "Model Exchange only")
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
    UNSUPPORTED("fmi3ActivateModelPartition", "Model Exchange only")
