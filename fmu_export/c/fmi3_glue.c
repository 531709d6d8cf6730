/* fmi3_glue.c - the FMI 3.0 Co-Simulation API over the instance core (fmu_instance.c).
 *
 * Thin: each function checks the instance pointer, translates its arguments and calls the
 * core. FMI 3.0 has no memory callbacks: the instance allocates with calloc/free, always
 * through the allocator stored in the instance. Every function of fmi3Functions.h is defined;
 * those of Model Exchange, Scheduled Execution, event mode, clocks and the types this FMU
 * has no variable of answer fmi3Error with a message.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_instance.h"

typedef struct {
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} Fmi3Host;

static void *own_allocate(void *env, size_t nobj, size_t size)
{
    (void)env;
    return calloc(nobj, size);
}

static void own_release(void *env, void *obj)
{
    (void)env;
    free(obj);
}

static void host_log(void *env, const char *name, ModelStatus status, const char *category,
                     const char *message)
{
    const Fmi3Host *host = (const Fmi3Host *)env;
    (void)name;
    if (host != NULL && host->log != NULL)
        host->log(host->env, (fmi3Status)status, category, message);
}

static fmi3Status invalid(const char *fn)
{
    fprintf(stderr, "%s: %s called with a NULL or freed instance\n", MODEL_IDENTIFIER, fn);
    return fmi3Error;
}

#define INSTANCE(c, fn)                                   \
    FmuInstance *inst = (FmuInstance *)(c);               \
    if (!fmu_valid(inst)) return invalid(fn)

static fmi3Status unsupported(FmuInstance *inst, const char *fn)
{
    fmu_log(inst, MODEL_ERROR, "%s is not supported by this Co-Simulation FMU", fn);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    INSTANCE(instance, "fmi3SetDebugLogging");
    return (fmi3Status)fmu_set_debug_logging(inst, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Fmi3Host *host;
    FmuInstance *inst;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode and intermediate variables are "
                       "not supported (hasEventMode=\"false\", providesIntermediateUpdate="
                       "\"false\")");
        return NULL;
    }
    host = (Fmi3Host *)calloc(1, sizeof(Fmi3Host));
    if (host == NULL) return NULL;
    host->log = logMessage;
    host->env = instanceEnvironment;
    inst = fmu_instantiate(instanceName, instantiationToken, 3, own_allocate, own_release, NULL,
                           host_log, host, loggingOn);
    if (inst == NULL) free(host);
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    FmuInstance *inst = (FmuInstance *)instance;
    void *host;
    if (!fmu_valid(inst)) {
        (void)invalid("fmi3FreeInstance");
        return;
    }
    host = inst->host_env;
    fmu_free(inst);
    free(host);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    const char *fn = "fmi3EnterInitializationMode";
    INSTANCE(instance, fn);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (fmu_setup_experiment(inst, fn, startTime) != MODEL_OK) return fmi3Error;
    return (fmi3Status)fmu_enter_initialization(inst, fn);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    INSTANCE(instance, "fmi3ExitInitializationMode");
    return (fmi3Status)fmu_exit_initialization(inst, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    INSTANCE(instance, "fmi3EnterEventMode");
    return unsupported(inst, "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    INSTANCE(instance, "fmi3Terminate");
    return (fmi3Status)fmu_terminate(inst, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    INSTANCE(instance, "fmi3Reset");
    return (fmi3Status)fmu_reset(inst, "fmi3Reset");
}

/* ------------------------------------------------------------------ get / set */

static fmi3Status check_arrays(FmuInstance *inst, const char *fn, size_t nvr, const void *values,
                               size_t nValues)
{
    if (nValues != nvr) {
        fmu_log(inst, MODEL_ERROR, "%s: %lu values for %lu value references (every variable "
                "of this FMU is a scalar)", fn, (unsigned long)nValues, (unsigned long)nvr);
        return fmi3Error;
    }
    if (nvr > 0 && values == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: a NULL value array", fn);
        return fmi3Error;
    }
    return fmi3OK;
}

#define GET_BODY(fn, TYPE, field, CONVERT)                                                  \
    size_t i;                                                                               \
    INSTANCE(instance, fn);                                                                 \
    if (check_arrays(inst, fn, nValueReferences, values, nValues) != fmi3OK) return fmi3Error; \
    if (fmu_check_get(inst, fn, TYPE, valueReferences, nValueReferences) != MODEL_OK)       \
        return fmi3Error;                                                                   \
    fmu_refresh_outputs(inst);                                                              \
    for (i = 0; i < nValueReferences; i++)                                                  \
        values[i] = CONVERT(inst->values.field[fmu_variable(valueReferences[i])->index]);   \
    return fmi3OK

#define AS_IS(x) (x)
#define AS_BOOL(x) ((x) != 0)

/* FMI 3.0 wants exactly one independent variable: "time", value reference MODEL_N_VARIABLES
 * (the model's value references are 0 .. MODEL_N_VARIABLES - 1; native_build.py checks it). */
#define FMU_TIME_VR ((fmi3ValueReference)MODEL_N_VARIABLES)

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    const char *fn = "fmi3GetFloat64";
    size_t i;
    INSTANCE(instance, fn);
    if (check_arrays(inst, fn, nValueReferences, values, nValues) != fmi3OK) return fmi3Error;
    if (nValueReferences > 0 && valueReferences == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: a NULL value-reference array", fn);
        return fmi3Error;
    }
    for (i = 0; i < nValueReferences; i++)
        if (valueReferences[i] != FMU_TIME_VR
            && fmu_check_get(inst, fn, MODEL_REAL, &valueReferences[i], 1) != MODEL_OK)
            return fmi3Error;
    fmu_refresh_outputs(inst);
    for (i = 0; i < nValueReferences; i++)
        values[i] = valueReferences[i] == FMU_TIME_VR
                        ? inst->g.time
                        : inst->values.real[fmu_variable(valueReferences[i])->index];
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    GET_BODY("fmi3GetInt32", MODEL_INTEGER, integer, (fmi3Int32)AS_IS);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    GET_BODY("fmi3GetBoolean", MODEL_BOOLEAN, boolean, AS_BOOL);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, fmi3String values[], size_t nValues)
{
    GET_BODY("fmi3GetString", MODEL_STRING, string, AS_IS);
}

#define SET_BODY(fn, TYPE, STORE)                                                           \
    size_t i;                                                                               \
    ModelStatus st;                                                                         \
    INSTANCE(instance, fn);                                                                 \
    if (check_arrays(inst, fn, nValueReferences, values, nValues) != fmi3OK) return fmi3Error; \
    st = fmu_check_set(inst, fn, TYPE, valueReferences, nValueReferences);                  \
    if (st >= MODEL_ERROR) return fmi3Error;                                                \
    for (i = 0; i < nValueReferences; i++) {                                                \
        const ModelVariable *var = fmu_variable(valueReferences[i]);                        \
        if (!fmu_settable_now(inst, var)) continue;                                         \
        STORE;                                                                              \
        fmu_stored(inst, var);                                                              \
    }                                                                                       \
    return (fmi3Status)st

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    size_t j;
    for (j = 0; j < nValueReferences && valueReferences != NULL; j++)
        if (valueReferences[j] == FMU_TIME_VR && fmu_valid((FmuInstance *)instance)) {
            fmu_log((FmuInstance *)instance, MODEL_ERROR, "fmi3SetFloat64: time (value reference "
                    "%u) is the independent variable; it cannot be set", FMU_TIME_VR);
            return fmi3Error;
        }
    {
    SET_BODY("fmi3SetFloat64", MODEL_REAL, inst->values.real[var->index] = values[i]);
    }
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    SET_BODY("fmi3SetInt32", MODEL_INTEGER, inst->values.integer[var->index] = (int)values[i]);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    SET_BODY("fmi3SetBoolean", MODEL_BOOLEAN,
             inst->values.boolean[var->index] = values[i] ? 1 : 0);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const fmi3String values[], size_t nValues)
{
    const char *fn = "fmi3SetString";
    size_t i;
    ModelStatus st;
    INSTANCE(instance, fn);
    if (check_arrays(inst, fn, nValueReferences, values, nValues) != fmi3OK) return fmi3Error;
    st = fmu_check_set(inst, fn, MODEL_STRING, valueReferences, nValueReferences);
    if (st >= MODEL_ERROR) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) /* lengths first: on an error nothing changes */
        if (values[i] == NULL || strlen(values[i]) >= MODEL_STRING_CAPACITY)
            return (fmi3Status)fmu_set_string(inst, fn, fmu_variable(valueReferences[i]),
                                              values[i]);
    for (i = 0; i < nValueReferences; i++) {
        const ModelVariable *var = fmu_variable(valueReferences[i]);
        if (!fmu_settable_now(inst, var)) continue;
        (void)fmu_set_string(inst, fn, var, values[i]);
        fmu_stored(inst, var);
    }
    return (fmi3Status)st;
}

/* The types this FMU has no variable of: any value reference is of another type. */
static fmi3Status other_type(FmuInstance *inst, const char *fn, const char *type,
                             const fmi3ValueReference vr[], size_t nvr)
{
    const ModelVariable *var;
    if (nvr == 0) return fmi3OK;
    if (vr == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: a NULL value-reference array", fn);
        return fmi3Error;
    }
    var = fmu_variable(vr[0]);
    if (var == NULL)
        fmu_log(inst, MODEL_ERROR, "%s: value reference %u is not a variable of this FMU", fn,
                vr[0]);
    else
        fmu_log(inst, MODEL_ERROR, "%s: value reference %u (%s) is not a %s variable (this FMU "
                "has Float64, Int32, Boolean and String variables only)", fn, vr[0], var->name,
                type);
    return fmi3Error;
}

#define OTHER_GET(NAME, T, TYPE)                                                            \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],      \
                    size_t nValueReferences, T values[], size_t nValues)                    \
    {                                                                                       \
        INSTANCE(instance, #NAME);                                                          \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return other_type(inst, #NAME, TYPE, valueReferences, nValueReferences);            \
    }
#define OTHER_SET(NAME, T, TYPE)                                                            \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],      \
                    size_t nValueReferences, const T values[], size_t nValues)              \
    {                                                                                       \
        INSTANCE(instance, #NAME);                                                          \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return other_type(inst, #NAME, TYPE, valueReferences, nValueReferences);            \
    }

OTHER_GET(fmi3GetFloat32, fmi3Float32, "Float32")
OTHER_GET(fmi3GetInt8, fmi3Int8, "Int8")
OTHER_GET(fmi3GetUInt8, fmi3UInt8, "UInt8")
OTHER_GET(fmi3GetInt16, fmi3Int16, "Int16")
OTHER_GET(fmi3GetUInt16, fmi3UInt16, "UInt16")
OTHER_GET(fmi3GetUInt32, fmi3UInt32, "UInt32")
OTHER_GET(fmi3GetInt64, fmi3Int64, "Int64")
OTHER_GET(fmi3GetUInt64, fmi3UInt64, "UInt64")
OTHER_SET(fmi3SetFloat32, fmi3Float32, "Float32")
OTHER_SET(fmi3SetInt8, fmi3Int8, "Int8")
OTHER_SET(fmi3SetUInt8, fmi3UInt8, "UInt8")
OTHER_SET(fmi3SetInt16, fmi3Int16, "Int16")
OTHER_SET(fmi3SetUInt16, fmi3UInt16, "UInt16")
OTHER_SET(fmi3SetUInt32, fmi3UInt32, "UInt32")
OTHER_SET(fmi3SetInt64, fmi3Int64, "Int64")
OTHER_SET(fmi3SetUInt64, fmi3UInt64, "UInt64")

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    INSTANCE(instance, "fmi3GetBinary");
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return other_type(inst, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    INSTANCE(instance, "fmi3SetBinary");
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return other_type(inst, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    INSTANCE(instance, "fmi3GetClock");
    (void)values;
    return other_type(inst, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    INSTANCE(instance, "fmi3SetClock");
    (void)values;
    return other_type(inst, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    INSTANCE(instance, "fmi3GetNumberOfVariableDependencies");
    (void)valueReference;
    (void)nDependencies;
    return unsupported(inst, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    INSTANCE(instance, "fmi3GetVariableDependencies");
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return unsupported(inst, "fmi3GetVariableDependencies");
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    INSTANCE(instance, "fmi3GetFMUState");
    return (fmi3Status)fmu_get_state(inst, "fmi3GetFMUState", (void **)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    INSTANCE(instance, "fmi3SetFMUState");
    return (fmi3Status)fmu_set_state(inst, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    INSTANCE(instance, "fmi3FreeFMUState");
    return (fmi3Status)fmu_free_state(inst, "fmi3FreeFMUState", (void **)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size)
{
    INSTANCE(instance, "fmi3SerializedFMUStateSize");
    (void)FMUState;
    if (size == NULL) {
        fmu_log(inst, MODEL_ERROR, "fmi3SerializedFMUStateSize: size is NULL");
        return fmi3Error;
    }
    *size = fmu_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    INSTANCE(instance, "fmi3SerializeFMUState");
    return (fmi3Status)fmu_serialize(inst, "fmi3SerializeFMUState", FMUState, serializedState,
                                     size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    INSTANCE(instance, "fmi3DeserializeFMUState");
    return (fmi3Status)fmu_deserialize(inst, "fmi3DeserializeFMUState", serializedState, size,
                                       (void **)FMUState);
}

/* ------------------------------------------------------------------ not provided */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    INSTANCE(instance, "fmi3GetDirectionalDerivative");
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(inst, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    INSTANCE(instance, "fmi3GetAdjointDerivative");
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(inst, "fmi3GetAdjointDerivative");
}

#define UNSUPPORTED_0(NAME)                                                                 \
    fmi3Status NAME(fmi3Instance instance)                                                  \
    {                                                                                       \
        INSTANCE(instance, #NAME);                                                          \
        return unsupported(inst, #NAME);                                                    \
    }

UNSUPPORTED_0(fmi3EnterConfigurationMode)
UNSUPPORTED_0(fmi3ExitConfigurationMode)
UNSUPPORTED_0(fmi3EvaluateDiscreteStates)
UNSUPPORTED_0(fmi3EnterContinuousTimeMode)
UNSUPPORTED_0(fmi3EnterStepMode)

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    INSTANCE(instance, "fmi3GetIntervalDecimal");
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    return unsupported(inst, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    INSTANCE(instance, "fmi3GetIntervalFraction");
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return unsupported(inst, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    INSTANCE(instance, "fmi3GetShiftDecimal");
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return unsupported(inst, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    INSTANCE(instance, "fmi3GetShiftFraction");
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(inst, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    INSTANCE(instance, "fmi3SetIntervalDecimal");
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    return unsupported(inst, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    INSTANCE(instance, "fmi3SetIntervalFraction");
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(inst, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    INSTANCE(instance, "fmi3SetShiftDecimal");
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return unsupported(inst, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    INSTANCE(instance, "fmi3SetShiftFraction");
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(inst, "fmi3SetShiftFraction");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    INSTANCE(instance, "fmi3UpdateDiscreteStates");
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    return unsupported(inst, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    INSTANCE(instance, "fmi3CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return unsupported(inst, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    INSTANCE(instance, "fmi3SetTime");
    (void)time;
    return unsupported(inst, "fmi3SetTime");
}

#define UNSUPPORTED_ARRAY(NAME, T)                                                          \
    fmi3Status NAME(fmi3Instance instance, T values[], size_t n)                            \
    {                                                                                       \
        INSTANCE(instance, #NAME);                                                          \
        (void)values;                                                                       \
        (void)n;                                                                            \
        return unsupported(inst, #NAME);                                                    \
    }

UNSUPPORTED_ARRAY(fmi3SetContinuousStates, const fmi3Float64)
UNSUPPORTED_ARRAY(fmi3GetContinuousStateDerivatives, fmi3Float64)
UNSUPPORTED_ARRAY(fmi3GetEventIndicators, fmi3Float64)
UNSUPPORTED_ARRAY(fmi3GetContinuousStates, fmi3Float64)
UNSUPPORTED_ARRAY(fmi3GetNominalsOfContinuousStates, fmi3Float64)

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    INSTANCE(instance, "fmi3GetNumberOfEventIndicators");
    (void)nEventIndicators;
    return unsupported(inst, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    INSTANCE(instance, "fmi3GetNumberOfContinuousStates");
    (void)nContinuousStates;
    return unsupported(inst, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    INSTANCE(instance, "fmi3GetOutputDerivatives");
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return unsupported(inst, "fmi3GetOutputDerivatives");
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    ModelStatus st;
    INSTANCE(instance, "fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    st = fmu_do_step(inst, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = inst->g.failed ? fmi3True : fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->g.time;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    INSTANCE(instance, "fmi3ActivateModelPartition");
    (void)clockReference;
    (void)activationTime;
    return unsupported(inst, "fmi3ActivateModelPartition");
}
