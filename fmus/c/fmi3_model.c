/* The FMI 3.0 front of motorblocks' FMUs: Model Exchange and Co-Simulation over mb_core.h.
 *
 * Written by motorblocks (fmus/c/fmi3_model.c).  Every call checks its instance, its mode and its
 * value references and returns fmi3Error with a logged message when one is wrong.  Only the fmi3*
 * functions are exported (compile with -fvisibility=hidden).
 *
 * The modes each function may be called in are the FMI 3.0 standard's state machine: the "Allowed
 * Function Calls" of each state (section 2.3 for the common states, 3.2 Continuous-Time Mode, 4.2
 * Step Mode), given per interface kind as GET_INSTANCE(name, Model Exchange modes, Co-Simulation
 * modes).  FMU State Settable (every state) allows the logging, reset, free and FMU state functions;
 * the Initialized super state (Event, Continuous-Time and Step Mode) allows fmi3Terminate.  This
 * FMU's Co-Simulation has no Event Mode (hasEventMode is false), so the functions of Event Mode are
 * Model Exchange's only, and fmi3EnterStepMode (which leaves Event Mode) is never allowed.
 */
#include "fmi3Functions.h"
#include "mb_core.h"

static void emit3(Instance *s, int status, const char *category, const char *message) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)s->logger;
    if (log) log((fmi3InstanceEnvironment)s->env, (fmi3Status)status, category, message);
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
/* where a function may set values: every state but Terminated */
#define SET_ME (INST | INIT | EVT | CT)
#define SET_CS (INST | INIT | STEP)
/* the functions of the continuous states (Model Exchange only) */
#define STATES_ME (INIT | EVT | CT | TERM)
#define NO_EVENT_MODE "this FMU's Co-Simulation has no Event Mode (hasEventMode is false)"

#define GET_INSTANCE_WHY(fn, me, cs, never)                                                              \
    Instance *s = mb_find(instance);                                                                     \
    if (!s) return fmi3Error;                                                                            \
    if (mb_check_mode(s, fn, (me), (cs), (never)) != MB_OK) return fmi3Error;
#define GET_INSTANCE(fn, me, cs) GET_INSTANCE_WHY(fn, me, cs, NULL)

/* -------------------------------------------------------------------------- */
/* Version, logging, creation and destruction                                  */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    GET_INSTANCE("fmi3SetDebugLogging", ALL_ME, ALL_CS);
    return (fmi3Status)mb_set_logging(s, loggingOn, nCategories, categories);
}

static fmi3Instance instantiate(const char *fn, fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, int cs) {
    Instance *s;
    if (!token || strcmp(token, MB_TOKEN) != 0) {
        if (logMessage) {
            char buf[400];
            snprintf(buf, sizeof buf, "%s: instantiationToken %s does not match %s (is the modelDescription.xml "
                                      "from another FMU?)", fn, token ? token : "(null)", MB_TOKEN);
            logMessage(env, fmi3Error, "logStatusError", buf);
        }
        return NULL;
    }
    s = mb_new(instanceName, (void *)env, (void *)logMessage, emit3, loggingOn, cs);
    if (!s) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "out of memory");
        return NULL;
    }
    mb_log(s, MB_OK, "logEvents", "%s: instantiated %s", fn, s->name);
    return (fmi3Instance)s;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
#if MB_HAS_ME
    return instantiate("fmi3InstantiateModelExchange", instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage, 0);
#else
    (void)instanceName; (void)instantiationToken; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU was exported for Co-Simulation only");
    return NULL;
#endif
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
#if MB_HAS_CS
    if (eventModeUsed || nRequiredIntermediateVariables) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: this FMU has no events and no intermediate variables "
                       "(hasEventMode is false); instantiate with eventModeUsed false and none required");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage, 1);
#else
    (void)instanceName; (void)instantiationToken; (void)loggingOn; (void)eventModeUsed;
    (void)nRequiredIntermediateVariables;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateCoSimulation: this FMU was exported for Model Exchange only");
    return NULL;
#endif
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
                   "fmi3InstantiateScheduledExecution: this FMU supports Model Exchange and Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { mb_free(instance); }

/* -------------------------------------------------------------------------- */
/* Initialization, events, termination, reset                                 */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    GET_INSTANCE("fmi3EnterInitializationMode", INST, INST);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (mb_set_time(s, "fmi3EnterInitializationMode", startTime) != MB_OK) return fmi3Error;
    s->mode = ModeInitialization;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    GET_INSTANCE("fmi3ExitInitializationMode", INIT, INIT);
    if (mb_update(s) != MB_OK) return fmi3Error;
    s->mode = s->cs ? ModeStep : ModeEvent;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    GET_INSTANCE_WHY("fmi3EnterEventMode", CT, NONE, NO_EVENT_MODE);
    s->mode = ModeEvent;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    GET_INSTANCE("fmi3Terminate", EVT | CT, STEP);
    s->mode = ModeTerminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    GET_INSTANCE("fmi3Reset", ALL_ME, ALL_CS);
    mb_start_values(s);
    s->mode = ModeInstantiated;
    return fmi3OK;
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    GET_INSTANCE_WHY("fmi3EvaluateDiscreteStates", EVT, NONE, NO_EVENT_MODE);
    return (fmi3Status)MB_FAIL(s, "fmi3EvaluateDiscreteStates: not provided by this FMU (providesEvaluateDiscreteStates "
                                  "is false: there are no discrete states)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    GET_INSTANCE_WHY("fmi3UpdateDiscreteStates", EVT, NONE, NO_EVENT_MODE);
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
    GET_INSTANCE("fmi3EnterContinuousTimeMode", EVT, NONE);
    s->mode = ModeContinuousTime;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    GET_INSTANCE("fmi3CompletedIntegratorStep", CT, NONE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return (fmi3Status)MB_FAIL(s, "fmi3CompletedIntegratorStep: enterEventMode and terminateSimulation must not be NULL");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    GET_INSTANCE("fmi3SetTime", CT, NONE);
    return (fmi3Status)mb_set_time(s, "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    GET_INSTANCE("fmi3SetContinuousStates", CT, NONE);
    return (fmi3Status)mb_set_states(s, "fmi3SetContinuousStates", continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    GET_INSTANCE("fmi3GetContinuousStates", STATES_ME, NONE);
    return (fmi3Status)mb_get_block(s, "fmi3GetContinuousStates", VR_X, continuousStates, nContinuousStates, 0);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    GET_INSTANCE("fmi3GetContinuousStateDerivatives", STATES_ME, NONE);
    return (fmi3Status)mb_get_block(s, "fmi3GetContinuousStateDerivatives", VR_DX, derivatives, nContinuousStates, 1);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    GET_INSTANCE("fmi3GetEventIndicators", STATES_ME, NONE);
    (void)eventIndicators;
    if (nEventIndicators != 0)
        return (fmi3Status)MB_FAIL(s, "fmi3GetEventIndicators: nEventIndicators is %zu, expected 0", nEventIndicators);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    size_t i;
    GET_INSTANCE("fmi3GetNominalsOfContinuousStates", STATES_ME, NONE);
    if (nContinuousStates != MB_NX)
        return (fmi3Status)MB_FAIL(s, "fmi3GetNominalsOfContinuousStates: nContinuousStates is %zu, expected %d",
                                   nContinuousStates, MB_NX);
    if (MB_NX > 0 && !nominals) return (fmi3Status)MB_FAIL(s, "fmi3GetNominalsOfContinuousStates: nominals is NULL");
    for (i = 0; i < nContinuousStates; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    GET_INSTANCE("fmi3GetNumberOfEventIndicators", INST | EVT, NONE);
    if (!nEventIndicators) return (fmi3Status)MB_FAIL(s, "fmi3GetNumberOfEventIndicators: nEventIndicators is NULL");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    GET_INSTANCE("fmi3GetNumberOfContinuousStates", INST | EVT, NONE);
    if (!nContinuousStates) return (fmi3Status)MB_FAIL(s, "fmi3GetNumberOfContinuousStates: nContinuousStates is NULL");
    *nContinuousStates = MB_NX;
    return fmi3OK;
}

/* -------------------------------------------------------------------------- */
/* Co-Simulation                                                              */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    GET_INSTANCE_WHY("fmi3EnterStepMode", NONE, NONE, "it leaves Event Mode for Step Mode, and " NO_EVENT_MODE
                     " (a Co-Simulation instance is in Step Mode when initialization ends)");
    return fmi3Error; /* (not reached: no mode allows it) */
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    GET_INSTANCE("fmi3DoStep", NONE, STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)MB_FAIL(s, "fmi3DoStep: an output argument is NULL");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    if (mb_do_step(s, "fmi3DoStep", currentCommunicationPoint, communicationStepSize) != MB_OK) {
        *lastSuccessfulTime = currentCommunicationPoint;
        return fmi3Error;
    }
    *lastSuccessfulTime = s->v[VR_TIME];
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    GET_INSTANCE("fmi3GetOutputDerivatives", NONE, STEP | TERM);
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return (fmi3Status)MB_FAIL(s, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    {
        GET_INSTANCE_WHY("fmi3ActivateModelPartition", NONE, NONE,
                         "a Scheduled Execution function, and this FMU has no Scheduled Execution");
    }
    return fmi3Error; /* (not reached: no mode allows it) */
}

/* -------------------------------------------------------------------------- */
/* Float64 variables and partial derivatives                                   */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    GET_INSTANCE("fmi3GetFloat64", ALL_ME, ALL_CS);
    if (nValues != nValueReferences)
        return (fmi3Status)MB_FAIL(s, "fmi3GetFloat64: nValues is %zu, expected %zu (all variables are scalars)",
                                   nValues, nValueReferences);
    return (fmi3Status)mb_get(s, "fmi3GetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    GET_INSTANCE("fmi3SetFloat64", SET_ME, SET_CS);
    if (nValues != nValueReferences)
        return (fmi3Status)MB_FAIL(s, "fmi3SetFloat64: nValues is %zu, expected %zu (all variables are scalars)",
                                   nValues, nValueReferences);
    return (fmi3Status)mb_set(s, "fmi3SetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    GET_INSTANCE("fmi3GetDirectionalDerivative", STATES_ME, INIT | STEP | TERM);
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return (fmi3Status)MB_FAIL(s, "fmi3GetDirectionalDerivative: nSeed is %zu and nSensitivity %zu, expected %zu "
                                      "and %zu", nSeed, nSensitivity, nKnowns, nUnknowns);
    return (fmi3Status)mb_directional(s, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns, seed,
                                      sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    GET_INSTANCE("fmi3GetAdjointDerivative", STATES_ME, INIT | STEP | TERM);
    if (nSeed != nUnknowns || nSensitivity != nKnowns)
        return (fmi3Status)MB_FAIL(s, "fmi3GetAdjointDerivative: nSeed is %zu and nSensitivity %zu, expected %zu and "
                                      "%zu", nSeed, nSensitivity, nUnknowns, nKnowns);
    return (fmi3Status)mb_adjoint(s, "fmi3GetAdjointDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
}

/* -------------------------------------------------------------------------- */
/* FMU state                                                                  */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    GET_INSTANCE("fmi3GetFMUState", ALL_ME, ALL_CS);
    return (fmi3Status)mb_get_state(s, "fmi3GetFMUState", (void **)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    GET_INSTANCE("fmi3SetFMUState", ALL_ME, ALL_CS);
    return (fmi3Status)mb_set_state(s, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    GET_INSTANCE("fmi3FreeFMUState", ALL_ME, ALL_CS);
    return (fmi3Status)mb_free_state(s, "fmi3FreeFMUState", (void **)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    GET_INSTANCE("fmi3SerializedFMUStateSize", ALL_ME, ALL_CS);
    return (fmi3Status)mb_serialized_size(s, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    GET_INSTANCE("fmi3SerializeFMUState", ALL_ME, ALL_CS);
    return (fmi3Status)mb_serialize(s, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    GET_INSTANCE("fmi3DeserializeFMUState", ALL_ME, ALL_CS);
    return (fmi3Status)mb_deserialize(s, "fmi3DeserializeFMUState", serializedState, size, (void **)FMUState);
}

/* -------------------------------------------------------------------------- */
/* Other variable types: this FMU has none                                    */

#define NO_SUCH_TYPE(T, CT)                                                                              \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],             \
                          size_t nValueReferences, CT values[], size_t nValues) {                         \
        GET_INSTANCE("fmi3Get" #T, ALL_ME, ALL_CS);                                                      \
        (void)values; (void)nValues;                                                                     \
        if (nValueReferences == 0) return fmi3OK;                                                        \
        return (fmi3Status)MB_FAIL(s, "fmi3Get" #T ": no " #T " variable has value reference %u (this "  \
                                      "FMU has only Float64 variables)", valueReferences ? valueReferences[0] : 0u); \
    }                                                                                                    \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],             \
                          size_t nValueReferences, const CT values[], size_t nValues) {                   \
        GET_INSTANCE("fmi3Set" #T, SET_ME, SET_CS);                                                      \
        (void)values; (void)nValues;                                                                     \
        if (nValueReferences == 0) return fmi3OK;                                                        \
        return (fmi3Status)MB_FAIL(s, "fmi3Set" #T ": no " #T " variable has value reference %u (this "  \
                                      "FMU has only Float64 variables)", valueReferences ? valueReferences[0] : 0u); \
    }

NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(Int32, fmi3Int32)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)
NO_SUCH_TYPE(Boolean, fmi3Boolean)
NO_SUCH_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    GET_INSTANCE("fmi3GetBinary", ALL_ME, ALL_CS);
    (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return (fmi3Status)MB_FAIL(s, "fmi3GetBinary: no Binary variable has value reference %u",
                               valueReferences ? valueReferences[0] : 0u);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    GET_INSTANCE("fmi3SetBinary", SET_ME, SET_CS);
    (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return (fmi3Status)MB_FAIL(s, "fmi3SetBinary: no Binary variable has value reference %u",
                               valueReferences ? valueReferences[0] : 0u);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    GET_INSTANCE_WHY("fmi3GetClock", EVT, NONE, NO_EVENT_MODE);
    (void)values;
    if (nValueReferences == 0) return fmi3OK;
    return (fmi3Status)MB_FAIL(s, "fmi3GetClock: no Clock variable has value reference %u",
                               valueReferences ? valueReferences[0] : 0u);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    GET_INSTANCE_WHY("fmi3SetClock", EVT, NONE, NO_EVENT_MODE);
    (void)values;
    if (nValueReferences == 0) return fmi3OK;
    return (fmi3Status)MB_FAIL(s, "fmi3SetClock: no Clock variable has value reference %u",
                               valueReferences ? valueReferences[0] : 0u);
}

/* -------------------------------------------------------------------------- */
/* Unsupported capabilities (the modelDescription.xml does not claim them)    */
/* (the reason given where no mode allows the call is fmi3ExitConfigurationMode's: no other has none) */

#define UNSUPPORTED(fn, me, cs, what)                                                                    \
    {                                                                                                    \
        GET_INSTANCE_WHY(fn, me, cs, "it is only for Configuration Mode, and this FMU has no structural "  \
                                     "parameters");                                                      \
        return (fmi3Status)MB_FAIL(s, fn ": not supported by this FMU (" what ")");                      \
    }

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies", ALL_ME, ALL_CS, "read the dependencies from modelDescription.xml")

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
    UNSUPPORTED("fmi3GetVariableDependencies", ALL_ME, ALL_CS, "read the dependencies from modelDescription.xml")

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
    UNSUPPORTED("fmi3EnterConfigurationMode", INST | EVT, INST | STEP, "there are no structural parameters")
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
    UNSUPPORTED("fmi3ExitConfigurationMode", NONE, NONE, "there are no structural parameters")

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
    UNSUPPORTED("fmi3GetIntervalDecimal", INIT | EVT, INIT, "there are no clocks")
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
    UNSUPPORTED("fmi3GetIntervalFraction", INIT | EVT, INIT, "there are no clocks")
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
    UNSUPPORTED("fmi3GetShiftDecimal", INIT, INIT, "there are no clocks")
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3GetShiftFraction", INIT, INIT, "there are no clocks")
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
    UNSUPPORTED("fmi3SetIntervalDecimal", INIT, INIT, "there are no clocks")
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3SetIntervalFraction", INIT, INIT, "there are no clocks")
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
    UNSUPPORTED("fmi3SetShiftDecimal", INIT, INIT, "there are no clocks")
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3SetShiftFraction", INIT, INIT, "there are no clocks")
