/* The FMI 2.0 front of motorblocks' FMUs: Model Exchange and Co-Simulation over mb_core.h.
 *
 * Written by motorblocks (fmus/c/fmi2_model.c).  Every call checks its instance, its state and its
 * value references and returns fmi2Error with a logged message when one is wrong.  Only the fmi2*
 * functions are exported (compile with -fvisibility=hidden).  FMI 2.0's states map onto the core's
 * modes: instantiated, initialization mode, event mode and continuous-time mode (Model Exchange),
 * step complete (Co-Simulation: the core's Step Mode), terminated.
 *
 * The modes each function may be called in are the FMI 2.0 standard's tables of allowed calls
 * (section 3.2.3 for Model Exchange, 4.2.4 for Co-Simulation), given per interface kind as
 * GET_INSTANCE(name, Model Exchange modes, Co-Simulation modes).  fmi2DoStep never returns
 * fmi2Pending, so there is no stepInProgress (fmi2CancelStep is never allowed).
 */
#include "fmi2Functions.h"
#define MB_STEP_MODE_NAME "stepComplete"
#include "mb_core.h"

static void emit2(Instance *s, int status, const char *category, const char *message) {
    fmi2CallbackLogger log = (fmi2CallbackLogger)s->logger;
    if (log) log((fmi2ComponentEnvironment)s->env, s->name, (fmi2Status)status, category, "%s", message);
}

#define INST ModeInstantiated
#define INIT ModeInitialization
#define EVT ModeEvent
#define CT ModeContinuousTime
#define STEP ModeStep
#define TERM ModeTerminated
#define ALL_ME MB_ME_MODES
#define ALL_CS MB_CS_MODES
#define NONE 0u
/* fmi2GetXXX: not before the initialization mode */
#define GET_ME (INIT | EVT | CT | TERM)
#define GET_CS (INIT | STEP | TERM)

#define GET_INSTANCE_WHY(fn, me, cs, never)                                                              \
    Instance *s = mb_find(c);                                                                            \
    if (!s) return fmi2Error;                                                                            \
    if (mb_check_mode(s, fn, (me), (cs), (never)) != MB_OK) return fmi2Error;
#define GET_INSTANCE(fn, me, cs) GET_INSTANCE_WHY(fn, me, cs, NULL)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    GET_INSTANCE("fmi2SetDebugLogging", ALL_ME, ALL_CS);
    return (fmi2Status)mb_set_logging(s, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *s;
    fmi2CallbackLogger log = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    const char *name = instanceName ? instanceName : MB_MODEL_IDENTIFIER;
    int cs = fmuType == fmi2CoSimulation;
    (void)fmuResourceLocation; (void)visible;
    if (!fmuGUID || strcmp(fmuGUID, MB_TOKEN) != 0) {
        if (log) log(env, name, fmi2Error, "logStatusError", "fmi2Instantiate: GUID %s does not match %s (is the "
                     "modelDescription.xml from another FMU?)", fmuGUID ? fmuGUID : "(null)", MB_TOKEN);
        return NULL;
    }
    if ((cs && !MB_HAS_CS) || (!cs && !MB_HAS_ME) || (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange)) {
        if (log) log(env, name, fmi2Error, "logStatusError", "fmi2Instantiate: this FMU was exported for %s only",
                     MB_HAS_CS ? "Co-Simulation" : "Model Exchange");
        return NULL;
    }
    s = mb_new(name, (void *)env, (void *)log, emit2, loggingOn, cs);
    if (!s) {
        if (log) log(env, name, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    mb_log(s, MB_OK, "logEvents", "fmi2Instantiate: instantiated %s", s->name);
    return (fmi2Component)s;
}

void fmi2FreeInstance(fmi2Component c) { mb_free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    GET_INSTANCE("fmi2SetupExperiment", INST, INST);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)mb_set_time(s, "fmi2SetupExperiment", startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GET_INSTANCE("fmi2EnterInitializationMode", INST, INST);
    s->mode = ModeInitialization;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GET_INSTANCE("fmi2ExitInitializationMode", INIT, INIT);
    if (mb_update(s) != MB_OK) return fmi2Error;
    s->mode = s->cs ? ModeStep : ModeEvent;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GET_INSTANCE("fmi2Terminate", EVT | CT, STEP);
    s->mode = ModeTerminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    GET_INSTANCE("fmi2Reset", ALL_ME, ALL_CS);
    mb_start_values(s);
    s->mode = ModeInstantiated;
    return fmi2OK;
}

/* -------------------------------------------------------------------------- */
/* Values                                                                     */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GET_INSTANCE("fmi2GetReal", GET_ME, GET_CS);
    return (fmi2Status)mb_get(s, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    GET_INSTANCE("fmi2SetReal", INST | INIT | EVT | CT, INST | INIT | STEP);
    return (fmi2Status)mb_set(s, "fmi2SetReal", vr, nvr, value);
}

#define NO_SUCH_TYPE(T, CT)                                                                              \
    fmi2Status fmi2Get##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, CT value[]) {      \
        GET_INSTANCE("fmi2Get" #T, GET_ME, GET_CS);                                                      \
        (void)value;                                                                                     \
        if (nvr == 0) return fmi2OK;                                                                     \
        return (fmi2Status)MB_FAIL(s, "fmi2Get" #T ": no " #T " variable has value reference %u (this "  \
                                      "FMU has only Real variables)", vr ? vr[0] : 0u);                   \
    }                                                                                                    \
    fmi2Status fmi2Set##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const CT value[]) { \
        GET_INSTANCE("fmi2Set" #T, INST | INIT | EVT, INST | INIT | STEP);                               \
        (void)value;                                                                                     \
        if (nvr == 0) return fmi2OK;                                                                     \
        return (fmi2Status)MB_FAIL(s, "fmi2Set" #T ": no " #T " variable has value reference %u (this "  \
                                      "FMU has only Real variables)", vr ? vr[0] : 0u);                   \
    }

NO_SUCH_TYPE(Integer, fmi2Integer)
NO_SUCH_TYPE(Boolean, fmi2Boolean)
NO_SUCH_TYPE(String, fmi2String)

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    GET_INSTANCE("fmi2GetDirectionalDerivative", GET_ME, GET_CS);
    return (fmi2Status)mb_directional(s, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                                      dvKnown, dvUnknown);
}

/* -------------------------------------------------------------------------- */
/* FMU state                                                                  */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GET_INSTANCE("fmi2GetFMUstate", ALL_ME, ALL_CS);
    return (fmi2Status)mb_get_state(s, "fmi2GetFMUstate", (void **)FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    GET_INSTANCE("fmi2SetFMUstate", ALL_ME, ALL_CS);
    return (fmi2Status)mb_set_state(s, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GET_INSTANCE("fmi2FreeFMUstate", ALL_ME, ALL_CS);
    return (fmi2Status)mb_free_state(s, "fmi2FreeFMUstate", (void **)FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    GET_INSTANCE("fmi2SerializedFMUstateSize", ALL_ME, ALL_CS);
    return (fmi2Status)mb_serialized_size(s, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    GET_INSTANCE("fmi2SerializeFMUstate", ALL_ME, ALL_CS);
    return (fmi2Status)mb_serialize(s, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    GET_INSTANCE("fmi2DeSerializeFMUstate", ALL_ME, ALL_CS);
    return (fmi2Status)mb_deserialize(s, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                      (void **)FMUstate);
}

/* -------------------------------------------------------------------------- */
/* Model Exchange                                                             */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    GET_INSTANCE("fmi2EnterEventMode", EVT | CT, NONE);
    s->mode = ModeEvent;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    GET_INSTANCE("fmi2NewDiscreteStates", EVT, NONE);
    if (!info) return (fmi2Status)MB_FAIL(s, "fmi2NewDiscreteStates: eventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    GET_INSTANCE("fmi2EnterContinuousTimeMode", EVT, NONE);
    s->mode = ModeContinuousTime;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    GET_INSTANCE("fmi2CompletedIntegratorStep", CT, NONE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return (fmi2Status)MB_FAIL(s, "fmi2CompletedIntegratorStep: enterEventMode and terminateSimulation must not be NULL");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    GET_INSTANCE("fmi2SetTime", CT, NONE);
    return (fmi2Status)mb_set_time(s, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    GET_INSTANCE("fmi2SetContinuousStates", CT, NONE);
    return (fmi2Status)mb_set_states(s, "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    GET_INSTANCE("fmi2GetDerivatives", GET_ME, NONE);
    return (fmi2Status)mb_get_block(s, "fmi2GetDerivatives", VR_DX, derivatives, nx, 1);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    GET_INSTANCE("fmi2GetEventIndicators", GET_ME, NONE);
    (void)eventIndicators;
    if (ni != 0) return (fmi2Status)MB_FAIL(s, "fmi2GetEventIndicators: ni is %zu, expected 0", ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    GET_INSTANCE("fmi2GetContinuousStates", GET_ME, NONE);
    return (fmi2Status)mb_get_block(s, "fmi2GetContinuousStates", VR_X, x, nx, 0);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    GET_INSTANCE("fmi2GetNominalsOfContinuousStates", ALL_ME, NONE);
    if (nx != MB_NX) return (fmi2Status)MB_FAIL(s, "fmi2GetNominalsOfContinuousStates: nx is %zu, expected %d", nx, MB_NX);
    if (MB_NX > 0 && !x_nominal) return (fmi2Status)MB_FAIL(s, "fmi2GetNominalsOfContinuousStates: x_nominal is NULL");
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* -------------------------------------------------------------------------- */
/* Co-Simulation                                                              */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    GET_INSTANCE("fmi2DoStep", NONE, STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)mb_do_step(s, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    GET_INSTANCE_WHY("fmi2CancelStep", NONE, NONE, "it is only for stepInProgress, and fmi2DoStep never returns "
                                                   "fmi2Pending (the step is done when it returns)");
    return fmi2Error; /* (not reached: no mode allows it) */
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    GET_INSTANCE("fmi2SetRealInputDerivatives", NONE, INST | INIT | STEP);
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)MB_FAIL(s, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    GET_INSTANCE("fmi2GetRealOutputDerivatives", NONE, STEP | TERM);
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)MB_FAIL(s, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value) {
    GET_INSTANCE("fmi2GetStatus", NONE, STEP | TERM);
    if (!value) return (fmi2Status)MB_FAIL(s, "fmi2GetStatus: value is NULL");
    if (kind != fmi2DoStepStatus) return (fmi2Status)MB_FAIL(s, "fmi2GetStatus: only fmi2DoStepStatus is kept");
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value) {
    GET_INSTANCE("fmi2GetRealStatus", NONE, STEP | TERM);
    if (!value) return (fmi2Status)MB_FAIL(s, "fmi2GetRealStatus: value is NULL");
    if (kind != fmi2LastSuccessfulTime) return (fmi2Status)MB_FAIL(s, "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
    *value = s->v[VR_TIME];
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value) {
    GET_INSTANCE("fmi2GetIntegerStatus", NONE, STEP | TERM);
    (void)kind; (void)value;
    return (fmi2Status)MB_FAIL(s, "fmi2GetIntegerStatus: no integer status is kept");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value) {
    GET_INSTANCE("fmi2GetBooleanStatus", NONE, STEP | TERM);
    if (!value) return (fmi2Status)MB_FAIL(s, "fmi2GetBooleanStatus: value is NULL");
    if (kind != fmi2Terminated) return (fmi2Status)MB_FAIL(s, "fmi2GetBooleanStatus: only fmi2Terminated");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value) {
    GET_INSTANCE("fmi2GetStringStatus", NONE, STEP | TERM);
    (void)kind; (void)value;
    return (fmi2Status)MB_FAIL(s, "fmi2GetStringStatus: no string status is kept");
}
