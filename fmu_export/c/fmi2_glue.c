/* fmi2_glue.c - the FMI 2.0 Co-Simulation API over the instance core (fmu_instance.c).
 *
 * Thin: each function checks the instance pointer, translates its arguments and calls the
 * core. Memory comes from the host's allocateMemory/freeMemory (the model description says
 * canNotUseMemoryManagementFunctions="false").
 */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_instance.h"

/* A copy of the host's callbacks (FMI 2.0: the struct need not outlive fmi2Instantiate). */
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
} Fmi2Host;

static void *host_allocate(void *env, size_t nobj, size_t size)
{
    return ((Fmi2Host *)env)->allocate(nobj, size);
}

static void host_release(void *env, void *obj)
{
    if (obj != NULL) ((Fmi2Host *)env)->release(obj);
}

/* The logger is printf-like: the message goes through it with every '%' doubled. */
static void host_log(void *env, const char *name, ModelStatus status, const char *category,
                     const char *message)
{
    const Fmi2Host *host = (const Fmi2Host *)env;
    char escaped[2048];
    size_t i = 0;
    if (host == NULL || host->logger == NULL) return;
    for (; *message != '\0' && i + 2 < sizeof escaped; message++) {
        if (*message == '%') escaped[i++] = '%';
        escaped[i++] = *message;
    }
    escaped[i] = '\0';
    host->logger(host->env, name, (fmi2Status)status, category, escaped);
}

static fmi2Status invalid(const char *fn)
{
    fprintf(stderr, "%s: %s called with a NULL or freed instance\n", MODEL_IDENTIFIER, fn);
    return fmi2Error;
}

#define INSTANCE(c, fn)                                   \
    FmuInstance *inst = (FmuInstance *)(c);               \
    if (!fmu_valid(inst)) return invalid(fn)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    INSTANCE(c, "fmi2SetDebugLogging");
    return (fmi2Status)fmu_set_debug_logging(inst, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Fmi2Host *host;
    FmuInstance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        fprintf(stderr, "%s: fmi2Instantiate: the callback functions (allocateMemory, "
                "freeMemory) are missing\n", MODEL_IDENTIFIER);
        if (functions != NULL && functions->logger != NULL)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "fmi2Instantiate: allocateMemory or freeMemory "
                              "is NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger != NULL)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "fmi2Instantiate: this FMU supports "
                              "Co-Simulation only (fmuType = fmi2CoSimulation)");
        return NULL;
    }
    host = (Fmi2Host *)functions->allocateMemory(1, sizeof(Fmi2Host));
    if (host == NULL) return NULL;
    host->logger = functions->logger;
    host->allocate = functions->allocateMemory;
    host->release = functions->freeMemory;
    host->env = functions->componentEnvironment;
    inst = fmu_instantiate(instanceName, fmuGUID, 2, host_allocate, host_release, host,
                           host_log, host, loggingOn);
    if (inst == NULL) functions->freeMemory(host);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    FmuInstance *inst = (FmuInstance *)c;
    Fmi2Host *host;
    if (!fmu_valid(inst)) {
        (void)invalid("fmi2FreeInstance");
        return;
    }
    host = (Fmi2Host *)inst->alloc_env;
    fmu_free(inst);
    host->release(host);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    INSTANCE(c, "fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return (fmi2Status)fmu_setup_experiment(inst, "fmi2SetupExperiment", startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE(c, "fmi2EnterInitializationMode");
    return (fmi2Status)fmu_enter_initialization(inst, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE(c, "fmi2ExitInitializationMode");
    return (fmi2Status)fmu_exit_initialization(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    INSTANCE(c, "fmi2Terminate");
    return (fmi2Status)fmu_terminate(inst, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE(c, "fmi2Reset");
    return (fmi2Status)fmu_reset(inst, "fmi2Reset");
}

/* ------------------------------------------------------------------ get / set */

static fmi2Status check_array(FmuInstance *inst, const char *fn, size_t nvr, const void *value)
{
    if (nvr > 0 && value == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: %lu values but a NULL value array", fn,
                (unsigned long)nvr);
        return fmi2Error;
    }
    return fmi2OK;
}

#define GET_BODY(fn, TYPE, field)                                                          \
    size_t i;                                                                              \
    INSTANCE(c, fn);                                                                       \
    if (check_array(inst, fn, nvr, value) != fmi2OK) return fmi2Error;                     \
    if (fmu_check_get(inst, fn, TYPE, vr, nvr) != MODEL_OK) return fmi2Error;              \
    fmu_refresh_outputs(inst);                                                             \
    for (i = 0; i < nvr; i++) value[i] = inst->values.field[fmu_variable(vr[i])->index];  \
    return fmi2OK

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    GET_BODY("fmi2GetReal", MODEL_REAL, real);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    GET_BODY("fmi2GetInteger", MODEL_INTEGER, integer);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    GET_BODY("fmi2GetBoolean", MODEL_BOOLEAN, boolean);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    GET_BODY("fmi2GetString", MODEL_STRING, string);
}

#define SET_BODY(fn, TYPE, STORE)                                                          \
    size_t i;                                                                              \
    ModelStatus st;                                                                        \
    INSTANCE(c, fn);                                                                       \
    if (check_array(inst, fn, nvr, value) != fmi2OK) return fmi2Error;                     \
    st = fmu_check_set(inst, fn, TYPE, vr, nvr);                                           \
    if (st >= MODEL_ERROR) return fmi2Error;                                               \
    for (i = 0; i < nvr; i++) {                                                            \
        const ModelVariable *var = fmu_variable(vr[i]);                                    \
        if (!fmu_settable_now(inst, var)) continue;                                        \
        STORE;                                                                             \
        fmu_stored(inst, var);                                                             \
    }                                                                                      \
    return (fmi2Status)st

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    SET_BODY("fmi2SetReal", MODEL_REAL, inst->values.real[var->index] = value[i]);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    SET_BODY("fmi2SetInteger", MODEL_INTEGER, inst->values.integer[var->index] = value[i]);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    SET_BODY("fmi2SetBoolean", MODEL_BOOLEAN,
             inst->values.boolean[var->index] = value[i] ? 1 : 0);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    size_t i;
    ModelStatus st;
    INSTANCE(c, "fmi2SetString");
    if (check_array(inst, "fmi2SetString", nvr, value) != fmi2OK) return fmi2Error;
    st = fmu_check_set(inst, "fmi2SetString", MODEL_STRING, vr, nvr);
    if (st >= MODEL_ERROR) return fmi2Error;
    for (i = 0; i < nvr; i++) { /* lengths first: on an error nothing is changed */
        if (value[i] == NULL || strlen(value[i]) >= MODEL_STRING_CAPACITY)
            return (fmi2Status)fmu_set_string(inst, "fmi2SetString", fmu_variable(vr[i]),
                                              value[i]);
    }
    for (i = 0; i < nvr; i++) {
        const ModelVariable *var = fmu_variable(vr[i]);
        if (!fmu_settable_now(inst, var)) continue;
        (void)fmu_set_string(inst, "fmi2SetString", var, value[i]);
        fmu_stored(inst, var);
    }
    return (fmi2Status)st;
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    INSTANCE(c, "fmi2GetFMUstate");
    return (fmi2Status)fmu_get_state(inst, "fmi2GetFMUstate", (void **)FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    INSTANCE(c, "fmi2SetFMUstate");
    return (fmi2Status)fmu_set_state(inst, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    INSTANCE(c, "fmi2FreeFMUstate");
    return (fmi2Status)fmu_free_state(inst, "fmi2FreeFMUstate", (void **)FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    INSTANCE(c, "fmi2SerializedFMUstateSize");
    (void)FMUstate;
    if (size == NULL) {
        fmu_log(inst, MODEL_ERROR, "fmi2SerializedFMUstateSize: size is NULL");
        return fmi2Error;
    }
    *size = fmu_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    INSTANCE(c, "fmi2SerializeFMUstate");
    return (fmi2Status)fmu_serialize(inst, "fmi2SerializeFMUstate", FMUstate,
                                     (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    INSTANCE(c, "fmi2DeSerializeFMUstate");
    return (fmi2Status)fmu_deserialize(inst, "fmi2DeSerializeFMUstate",
                                       (const unsigned char *)serializedState, size,
                                       (void **)FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    INSTANCE(c, "fmi2GetDirectionalDerivative");
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    fmu_log(inst, MODEL_ERROR, "fmi2GetDirectionalDerivative is not provided "
            "(providesDirectionalDerivative=\"false\")");
    return fmi2Error;
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    INSTANCE(c, "fmi2SetRealInputDerivatives");
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    fmu_log(inst, MODEL_ERROR, "fmi2SetRealInputDerivatives is not supported "
            "(canInterpolateInputs=\"false\")");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    INSTANCE(c, "fmi2GetRealOutputDerivatives");
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    fmu_log(inst, MODEL_ERROR, "fmi2GetRealOutputDerivatives is not supported "
            "(maxOutputDerivativeOrder=\"0\")");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    INSTANCE(c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)fmu_do_step(inst, "fmi2DoStep", currentCommunicationPoint,
                                   communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    INSTANCE(c, "fmi2CancelStep");
    fmu_log(inst, MODEL_ERROR, "fmi2CancelStep: doStep never returns fmi2Pending here");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    INSTANCE(c, "fmi2GetStatus");
    if (value == NULL) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = inst->g.failed ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    INSTANCE(c, "fmi2GetRealStatus");
    if (value == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->g.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    INSTANCE(c, "fmi2GetIntegerStatus");
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    INSTANCE(c, "fmi2GetBooleanStatus");
    if (value == NULL) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = inst->g.failed ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    INSTANCE(c, "fmi2GetStringStatus");
    if (value == NULL) return fmi2Error;
    if (s == fmi2PendingStatus) {
        *value = "";
        return fmi2OK;
    }
    return fmi2Discard;
}
