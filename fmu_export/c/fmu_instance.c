/* fmu_instance.c - the instance core shared by the FMI 2.0 and FMI 3.0 glue (see the header). */
#include "fmu_instance.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* x as Python's repr writes it (model_format_real), into the caller's buffer: the glue's
 * messages read as the pythonfmu FMUs' ones. */
static const char *repr_real(char buf[32], double x)
{
    model_format_real(buf, 32, x);
    return buf;
}

#define FMU_INSTANCE_MAGIC 0x46a7c3e1UL
#define FMU_STATE_MAGIC 0x5e1f0a3dUL
#define FMU_SERIAL_VERSION 1u
#define FMU_MESSAGE_CAPACITY 1024

const char *const FMU_CATEGORY_NAMES[FMU_N_CATEGORIES] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};

static const char *const PHASE_NAMES[] = {"instantiated", "initialization mode",
                                          "step complete", "terminated", "error"};

struct FmuStateBlock {
    unsigned long magic;
    FmuStateBlock *next;
    FmuStateBlock *prev;
    FmuGlueState g;
    ModelValues values;
    void *data;
};

/* ------------------------------------------------------------------ logging */

static unsigned int category_bit(ModelStatus status)
{
    switch (status) {
    case MODEL_WARNING: return 1u << 0;
    case MODEL_DISCARD: return 1u << 1;
    case MODEL_ERROR: return 1u << 2;
    case MODEL_FATAL: return 1u << 3;
    default: return 1u << 4;
    }
}

static const char *category_name(ModelStatus status)
{
    switch (status) {
    case MODEL_WARNING: return FMU_CATEGORY_NAMES[0];
    case MODEL_DISCARD: return FMU_CATEGORY_NAMES[1];
    case MODEL_ERROR: return FMU_CATEGORY_NAMES[2];
    case MODEL_FATAL: return FMU_CATEGORY_NAMES[3];
    default: return FMU_CATEGORY_NAMES[4];
    }
}

static void emit(FmuInstance *inst, ModelStatus status, const char *message, int to_stderr)
{
    const unsigned int all = 1u << 4;
    if (inst->capture && status >= MODEL_DISCARD && inst->g.failure[0] == '\0') {
        strncpy(inst->g.failure, message, FMU_FAILURE_CAPACITY - 1);
        inst->g.failure[FMU_FAILURE_CAPACITY - 1] = '\0';
    }
    if (inst->host_log != NULL
        && ((inst->logging_on && (inst->categories & (category_bit(status) | all)))
            || status >= MODEL_ERROR))
        inst->host_log(inst->host_env, inst->name, status, category_name(status), message);
    if (status >= MODEL_DISCARD || to_stderr)
        fprintf(stderr, "%s '%s': %s\n", MODEL_IDENTIFIER, inst->name ? inst->name : "?",
                message);
}

static void vlog(FmuInstance *inst, ModelStatus status, const char *fmt, va_list ap)
{
    char message[FMU_MESSAGE_CAPACITY];
    vsnprintf(message, sizeof message, fmt, ap);
    emit(inst, status, message, 0);
}

void fmu_log(FmuInstance *inst, ModelStatus status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, fmt, ap);
    va_end(ap);
}

/* The ModelLogger handed to the model: routes to emit() (model_warn: on stderr too). */
static void model_sink(void *env, ModelStatus status, const char *category, const char *message)
{
    emit((FmuInstance *)env, status, message,
         category != NULL && strcmp(category, MODEL_CATEGORY_STDERR) == 0);
}

static void silent_sink(void *env, ModelStatus status, const char *category, const char *message)
{
    (void)env;
    (void)status;
    (void)category;
    (void)message;
}

ModelStatus fmu_set_debug_logging(FmuInstance *inst, int on, size_t n,
                                  const char *const categories[])
{
    unsigned int mask = 0;
    size_t i;
    int j;
    if (n > 0 && categories == NULL) {
        fmu_log(inst, MODEL_ERROR, "SetDebugLogging: %lu categories but a NULL array",
                (unsigned long)n);
        return MODEL_ERROR;
    }
    for (i = 0; i < n; i++) {
        int found = 0;
        for (j = 0; j < FMU_N_CATEGORIES && categories[i] != NULL; j++)
            if (strcmp(categories[i], FMU_CATEGORY_NAMES[j]) == 0) {
                mask |= 1u << j;
                found = 1;
            }
        if (!found) {
            fmu_log(inst, MODEL_ERROR,
                    "SetDebugLogging: unknown log category '%s' (allowed: logStatusWarning, "
                    "logStatusDiscard, logStatusError, logStatusFatal, logAll)",
                    categories[i] ? categories[i] : "(null)");
            return MODEL_ERROR;
        }
    }
    inst->logging_on = on ? 1 : 0;
    inst->categories = n == 0 ? (1u << FMU_N_CATEGORIES) - 1u : mask;
    return MODEL_OK;
}

/* ------------------------------------------------------------------ life cycle */

int fmu_valid(const FmuInstance *inst)
{
    return inst != NULL && inst->magic == FMU_INSTANCE_MAGIC;
}

static void fresh_values(FmuInstance *inst)
{
    int i;
    memset(&inst->values, 0, sizeof inst->values);
    for (i = 0; i < MODEL_N_REAL; i++) inst->values.real[i] = MODEL_REAL_START[i];
    for (i = 0; i < MODEL_N_INTEGER; i++) inst->values.integer[i] = MODEL_INTEGER_START[i];
    for (i = 0; i < MODEL_N_BOOLEAN; i++) inst->values.boolean[i] = MODEL_BOOLEAN_START[i];
    for (i = 0; i < MODEL_N_STRING; i++) {
        strncpy(inst->values.string[i], MODEL_STRING_START[i], MODEL_STRING_CAPACITY - 1);
        inst->values.string[i][MODEL_STRING_CAPACITY - 1] = '\0';
    }
}

static void fresh_state(FmuInstance *inst)
{
    memset(&inst->g, 0, sizeof inst->g);
    inst->g.phase = FMU_INSTANTIATED;
    inst->g.outputs_stale = 1;
    fresh_values(inst);
    memset(inst->data, 0, inst->data_size);
    fmu_refresh_outputs(inst);
}

FmuInstance *fmu_instantiate(const char *name, const char *token, int fmi_version,
                             FmuAllocate allocate, FmuRelease release, void *alloc_env,
                             FmuHostLog host_log, void *host_env, int logging_on)
{
    FmuInstance *inst;
    const char *shown = name != NULL ? name : "(null)";
    size_t len;
    if (allocate == NULL || release == NULL) {
        if (host_log)
            host_log(host_env, shown, MODEL_ERROR, "logStatusError",
                     "Instantiate: the memory callbacks allocateMemory/freeMemory are NULL");
        return NULL;
    }
    if (name == NULL || name[0] == '\0') {
        if (host_log)
            host_log(host_env, shown, MODEL_ERROR, "logStatusError",
                     "Instantiate: the instance name is NULL or empty");
        return NULL;
    }
    if (token == NULL || strcmp(token, MODEL_INSTANTIATION_TOKEN) != 0) {
        if (host_log)
            host_log(host_env, shown, MODEL_ERROR, "logStatusError",
                     "Instantiate: the GUID / instantiation token does not match this FMU's "
                     "(" MODEL_INSTANTIATION_TOKEN ")");
        return NULL;
    }
    inst = (FmuInstance *)allocate(alloc_env, 1, sizeof(FmuInstance));
    if (inst == NULL) {
        if (host_log)
            host_log(host_env, shown, MODEL_ERROR, "logStatusError",
                     "Instantiate: out of memory");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    len = strlen(name);
    inst->name = (char *)allocate(alloc_env, len + 1, 1);
    inst->data_size = model_data_size();
    inst->data = allocate(alloc_env, inst->data_size > 0 ? inst->data_size : 1, 1);
    if (inst->name == NULL || inst->data == NULL) {
        if (inst->name) release(alloc_env, inst->name);
        if (inst->data) release(alloc_env, inst->data);
        release(alloc_env, inst);
        if (host_log)
            host_log(host_env, shown, MODEL_ERROR, "logStatusError",
                     "Instantiate: out of memory");
        return NULL;
    }
    memcpy(inst->name, name, len + 1);
    inst->magic = FMU_INSTANCE_MAGIC;
    inst->fmi_version = fmi_version;
    inst->allocate = allocate;
    inst->release = release;
    inst->alloc_env = alloc_env;
    inst->host_log = host_log;
    inst->host_env = host_env;
    inst->logging_on = logging_on ? 1 : 0;
    inst->categories = (1u << FMU_N_CATEGORIES) - 1u;
    fresh_state(inst);
    return inst;
}

void fmu_free(FmuInstance *inst)
{
    FmuRelease release;
    void *env;
    if (!fmu_valid(inst)) return;
    release = inst->release;
    env = inst->alloc_env;
    while (inst->states != NULL) {
        FmuStateBlock *s = inst->states;
        inst->states = s->next;
        s->magic = 0;
        release(env, s->data);
        release(env, s);
    }
    inst->magic = 0;
    release(env, inst->data);
    release(env, inst->name);
    release(env, inst);
}

ModelStatus fmu_require_phase(FmuInstance *inst, const char *fn, unsigned int allowed_mask)
{
    int p = inst->g.phase;
    if (p < 0 || p > FMU_ERROR) p = FMU_ERROR;
    if (allowed_mask & FMU_MASK(p)) return MODEL_OK;
    fmu_log(inst, MODEL_ERROR, "%s is not allowed in state '%s'%s", fn, PHASE_NAMES[p],
            p == FMU_ERROR ? " (after an error only Reset and FreeInstance are allowed)" : "");
    return MODEL_ERROR;
}

ModelStatus fmu_setup_experiment(FmuInstance *inst, const char *fn, double start_time)
{
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_INSTANTIATED)) != MODEL_OK) return MODEL_ERROR;
    if (!isfinite(start_time)) {
        char a[32];
        fmu_log(inst, MODEL_ERROR, "%s: startTime = %s is not finite", fn,
                repr_real(a, start_time));
        return MODEL_ERROR;
    }
    inst->g.start_time = start_time;
    inst->g.time = start_time;
    inst->g.outputs_stale = 1;
    return MODEL_OK;
}

ModelStatus fmu_enter_initialization(FmuInstance *inst, const char *fn)
{
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_INSTANTIATED)) != MODEL_OK) return MODEL_ERROR;
    inst->g.phase = FMU_INITIALIZATION;
    return MODEL_OK;
}

ModelStatus fmu_exit_initialization(FmuInstance *inst, const char *fn)
{
    ModelLogger logger;
    ModelStatus st;
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_INITIALIZATION)) != MODEL_OK)
        return MODEL_ERROR;
    logger.log = model_sink;
    logger.env = inst;
    memset(inst->data, 0, inst->data_size);
    st = model_initialize(inst->data, &inst->values, inst->g.start_time, &logger);
    inst->g.outputs_stale = 0;
    inst->g.time = inst->g.start_time;
    if (st >= MODEL_DISCARD) { /* a bad parameter: initialization knows no discard */
        inst->g.phase = FMU_ERROR;
        fmu_log(inst, MODEL_ERROR, "%s failed (see the message above); the instance accepts "
                "Reset or FreeInstance", fn);
        return st == MODEL_FATAL ? MODEL_FATAL : MODEL_ERROR;
    }
    inst->g.phase = FMU_STEP_COMPLETE;
    return st;
}

static int grid_index(const FmuInstance *inst, double t, double *k)
{
    const double h0 = inst->g.grid_step, t0 = inst->g.start_time;
    double x, kr;
    if (!(h0 > 0.0)) return 0;
    x = (t - t0) / h0;
    if (!(x > -0.5 && x < 9.0e15)) return 0;
    kr = floor(x + 0.5);
    if (fabs(t - (t0 + kr * h0)) > MODEL_GRID_TOLERANCE * h0) return 0;
    *k = kr;
    return 1;
}

void fmu_snap_interval(FmuInstance *inst, double t, double h, double *ts, double *hs)
{
    double k0, k1;
    if (!(inst->g.grid_step > 0.0)) inst->g.grid_step = h;
    *ts = t;
    *hs = h;
    if (grid_index(inst, t, &k0) && grid_index(inst, t + h, &k1) && k1 > k0) {
        *ts = inst->g.start_time + k0 * inst->g.grid_step;
        *hs = (k1 - k0) * inst->g.grid_step;
    }
}

/* The index of the first Real output that is not finite (-1: none). */
static int first_bad_output(const ModelValues *v)
{
    int i;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const ModelVariable *var = &MODEL_VARIABLES[i];
        if (var->type == MODEL_REAL && var->causality == MODEL_OUTPUT
            && !isfinite(v->real[var->index]))
            return i;
    }
    return -1;
}

/* The glue's backstop of "OK means healthy" (each model checks its own quantities where it
 * computes them): a step that leaves a Real output non-finite is discarded, latched. */
static int unhealthy_outputs(FmuInstance *inst, double t)
{
    const int i = first_bad_output(&inst->values);
    char a[40], b[40];
    if (i < 0) return 0;
    model_format_real(a, sizeof a, t);
    model_format_real(b, sizeof b, inst->values.real[MODEL_VARIABLES[i].index]);
    inst->capture = 1;
    fmu_log(inst, MODEL_DISCARD, "t = %s: output %s = %s is not finite; the step is refused",
            a, MODEL_VARIABLES[i].name, b);
    inst->capture = 0;
    inst->g.failed = 1;
    return 1;
}

ModelStatus fmu_do_step(FmuInstance *inst, const char *fn, double t, double h)
{
    ModelLogger logger;
    ModelStatus st;
    double ts, hs;
    char a[32], b[32], c[32]; /* reals of a message */
    if (inst->g.phase == FMU_TERMINATED) {
        fmu_log(inst, MODEL_ERROR, "%s at t = %s after Terminate is not allowed", fn,
                repr_real(a, t));
        return MODEL_ERROR;
    }
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_STEP_COMPLETE)) != MODEL_OK) return MODEL_ERROR;
    if (inst->g.failed) {
        fmu_log(inst, MODEL_DISCARD, "step at t = %s refused: the instance failed earlier (%s)",
                repr_real(a, t), inst->g.failure);
        return MODEL_DISCARD;
    }
    if (!isfinite(t)) {
        fmu_log(inst, MODEL_ERROR, "%s: currentCommunicationPoint = %s is not finite", fn,
                repr_real(a, t));
        return MODEL_ERROR;
    }
    if (!(isfinite(h) && h > 0.0)) {
        fmu_log(inst, MODEL_ERROR,
                "%s: communicationStepSize = %s is out of range: must be finite and > 0", fn,
                repr_real(a, h));
        return MODEL_ERROR;
    }
    if (!isfinite(t + h)) {
        fmu_log(inst, MODEL_ERROR,
                "%s: currentCommunicationPoint + communicationStepSize = %s + %s = %s "
                "is not finite", fn, repr_real(a, t), repr_real(b, h), repr_real(c, t + h));
        return MODEL_ERROR;
    }
    fmu_snap_interval(inst, t, h, &ts, &hs);
    logger.log = model_sink;
    logger.env = inst;
    inst->capture = 1;
    st = model_do_step(inst->data, &inst->values, ts, hs, h, &logger);
    inst->capture = 0;
    if (st == MODEL_DISCARD) {
        inst->g.failed = 1;
        if (inst->g.failure[0] == '\0')
            snprintf(inst->g.failure, FMU_FAILURE_CAPACITY, "step at t = %s failed",
                     repr_real(a, t));
        return MODEL_DISCARD;
    }
    if (st >= MODEL_ERROR) {
        inst->g.phase = FMU_ERROR;
        return st;
    }
    if (unhealthy_outputs(inst, t)) return MODEL_DISCARD;
    inst->g.time = ts + hs;
    return st;
}

ModelStatus fmu_terminate(FmuInstance *inst, const char *fn)
{
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_STEP_COMPLETE)) != MODEL_OK) return MODEL_ERROR;
    inst->g.phase = FMU_TERMINATED;
    return MODEL_OK;
}

ModelStatus fmu_reset(FmuInstance *inst, const char *fn)
{
    (void)fn;
    fresh_state(inst);
    return MODEL_OK;
}

/* ------------------------------------------------------------------ values */

const ModelVariable *fmu_variable(unsigned int vr)
{
    int i;
    if (vr < (unsigned int)MODEL_N_VARIABLES && MODEL_VARIABLES[vr].vr == vr)
        return &MODEL_VARIABLES[vr];
    for (i = 0; i < MODEL_N_VARIABLES; i++)
        if (MODEL_VARIABLES[i].vr == vr) return &MODEL_VARIABLES[i];
    return NULL;
}

static const char *type_name(ModelType type)
{
    switch (type) {
    case MODEL_REAL: return "Real";
    case MODEL_INTEGER: return "Integer";
    case MODEL_BOOLEAN: return "Boolean";
    default: return "String";
    }
}

static const char *causality_name(ModelCausality c)
{
    switch (c) {
    case MODEL_PARAMETER: return "parameter";
    case MODEL_INPUT: return "input";
    case MODEL_OUTPUT: return "output";
    default: return "local variable";
    }
}

static ModelStatus check_vrs(FmuInstance *inst, const char *fn, ModelType type,
                             const unsigned int vr[], size_t nvr)
{
    size_t i;
    if (nvr > 0 && vr == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: %lu value references but a NULL array", fn,
                (unsigned long)nvr);
        return MODEL_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        const ModelVariable *var = fmu_variable(vr[i]);
        if (var == NULL) {
            fmu_log(inst, MODEL_ERROR, "%s: value reference %u is not a variable of this FMU "
                    "(%d variables)", fn, vr[i], MODEL_N_VARIABLES);
            return MODEL_ERROR;
        }
        if (var->type != type) {
            fmu_log(inst, MODEL_ERROR, "%s: value reference %u (%s) is a %s variable, not a %s",
                    fn, vr[i], var->name, type_name(var->type), type_name(type));
            return MODEL_ERROR;
        }
    }
    return MODEL_OK;
}

ModelStatus fmu_check_get(FmuInstance *inst, const char *fn, ModelType type,
                          const unsigned int vr[], size_t nvr)
{
    return check_vrs(inst, fn, type, vr, nvr);
}

int fmu_settable_now(const FmuInstance *inst, const ModelVariable *var)
{
    return !(var->causality == MODEL_PARAMETER && var->variability == MODEL_FIXED
             && inst->g.phase == FMU_STEP_COMPLETE);
}

ModelStatus fmu_check_set(FmuInstance *inst, const char *fn, ModelType type,
                          const unsigned int vr[], size_t nvr)
{
    size_t i;
    ModelStatus st = MODEL_OK;
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_INSTANTIATED) | FMU_MASK(FMU_INITIALIZATION)
                                        | FMU_MASK(FMU_STEP_COMPLETE)) != MODEL_OK)
        return MODEL_ERROR;
    if (check_vrs(inst, fn, type, vr, nvr) != MODEL_OK) return MODEL_ERROR;
    for (i = 0; i < nvr; i++) {
        const ModelVariable *var = fmu_variable(vr[i]);
        if (var->causality != MODEL_PARAMETER && var->causality != MODEL_INPUT) {
            fmu_log(inst, MODEL_ERROR, "%s: %s (value reference %u) is an %s; it cannot be set",
                    fn, var->name, vr[i], causality_name(var->causality));
            return MODEL_ERROR;
        }
        if (var->variability == MODEL_CONSTANT) {
            fmu_log(inst, MODEL_ERROR, "%s: %s (value reference %u) is a constant", fn,
                    var->name, vr[i]);
            return MODEL_ERROR;
        }
    }
    for (i = 0; i < nvr; i++) {
        const ModelVariable *var = fmu_variable(vr[i]);
        if (!fmu_settable_now(inst, var)) { /* as the pythonfmu FMUs: nothing is written */
            fmu_log(inst, MODEL_ERROR, "%s: parameter %s is fixed; setting it after "
                    "initialization is not allowed; nothing was written", fn, var->name);
            return MODEL_ERROR;
        }
    }
    return st;
}

void fmu_stored(FmuInstance *inst, const ModelVariable *var)
{
    if (var->causality == MODEL_PARAMETER
        && (inst->g.phase == FMU_INSTANTIATED || inst->g.phase == FMU_INITIALIZATION))
        inst->g.outputs_stale = 1;
}

ModelStatus fmu_set_string(FmuInstance *inst, const char *fn, const ModelVariable *var,
                           const char *value)
{
    size_t len;
    if (value == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: the value of %s is a NULL string", fn, var->name);
        return MODEL_ERROR;
    }
    len = strlen(value);
    if (len >= MODEL_STRING_CAPACITY) {
        fmu_log(inst, MODEL_ERROR, "%s: the value of %s is %lu bytes long; at most %d allowed",
                fn, var->name, (unsigned long)len, MODEL_STRING_CAPACITY - 1);
        return MODEL_ERROR;
    }
    memcpy(inst->values.string[var->index], value, len + 1);
    return MODEL_OK;
}

void fmu_refresh_outputs(FmuInstance *inst)
{
    ModelLogger logger;
    if (!inst->g.outputs_stale
        || !(inst->g.phase == FMU_INSTANTIATED || inst->g.phase == FMU_INITIALIZATION))
        return;
    /* Bad parameters are reported at ExitInitializationMode; here the outputs are computed
     * when the parameters allow it (as the pythonfmu FMUs publish them before the first step). */
    logger.log = silent_sink;
    logger.env = NULL;
    memset(inst->data, 0, inst->data_size);
    (void)model_initialize(inst->data, &inst->values, inst->g.start_time, &logger);
    memset(inst->data, 0, inst->data_size);
    inst->g.outputs_stale = 0;
}

/* ------------------------------------------------------------------ FMU states */

static FmuStateBlock *new_block(FmuInstance *inst)
{
    FmuStateBlock *s = (FmuStateBlock *)inst->allocate(inst->alloc_env, 1, sizeof(FmuStateBlock));
    if (s == NULL) return NULL;
    memset(s, 0, sizeof *s);
    s->data = inst->allocate(inst->alloc_env, inst->data_size > 0 ? inst->data_size : 1, 1);
    if (s->data == NULL) {
        inst->release(inst->alloc_env, s);
        return NULL;
    }
    s->magic = FMU_STATE_MAGIC;
    s->next = inst->states;
    if (inst->states) inst->states->prev = s;
    inst->states = s;
    return s;
}

/* The block `state` if this instance allocated it (found in its list), else NULL. */
static FmuStateBlock *own_block(FmuInstance *inst, const void *state)
{
    FmuStateBlock *s;
    for (s = inst->states; s != NULL; s = s->next)
        if ((const void *)s == state) return s;
    return NULL;
}

static ModelStatus not_own(FmuInstance *inst, const char *fn, const void *state)
{
    fmu_log(inst, MODEL_ERROR, "%s: the FMU state %p is NULL or was not made by this instance "
            "(or was freed)", fn, state);
    return MODEL_ERROR;
}

static void save_into(FmuInstance *inst, FmuStateBlock *s)
{
    memcpy(&s->g, &inst->g, sizeof s->g);
    memcpy(&s->values, &inst->values, sizeof s->values);
    memcpy(s->data, inst->data, inst->data_size);
}

ModelStatus fmu_get_state(FmuInstance *inst, const char *fn, void **state)
{
    FmuStateBlock *s;
    if (state == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: the FMUstate pointer is NULL", fn);
        return MODEL_ERROR;
    }
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_INSTANTIATED) | FMU_MASK(FMU_INITIALIZATION)
                                        | FMU_MASK(FMU_STEP_COMPLETE) | FMU_MASK(FMU_TERMINATED))
        != MODEL_OK)
        return MODEL_ERROR;
    if (*state != NULL) { /* reuse a state of this instance (FMI 2.0 / 3.0 allow it) */
        s = own_block(inst, *state);
        if (s == NULL) return not_own(inst, fn, *state);
    } else {
        s = new_block(inst);
        if (s == NULL) {
            fmu_log(inst, MODEL_ERROR, "%s: out of memory", fn);
            return MODEL_ERROR;
        }
    }
    save_into(inst, s);
    *state = s;
    return MODEL_OK;
}

/* A state is a state of this FMU or it is refused (issue 21): the glue part (life-cycle
 * fields in range, times finite, every Real parameter and output finite, every Boolean 0 or
 * 1, strings terminated) and the model part (model_validate_state: the structure is what the
 * state's parameters build, the learned values finite and in range). The FNV checksum of a
 * serialized state protects against corruption; this protects against forgery. */
static ModelStatus validate_state(FmuInstance *inst, const char *fn, const FmuGlueState *g,
                                  const ModelValues *values, const void *data)
{
    ModelLogger logger;
    int i;
    char a[40];
    if (g->phase < FMU_INSTANTIATED || g->phase > FMU_TERMINATED || (g->failed != 0 && g->failed != 1)
        || (g->outputs_stale != 0 && g->outputs_stale != 1) || g->pad_ != 0
        || !isfinite(g->start_time) || !isfinite(g->time)
        || !(isfinite(g->grid_step) && g->grid_step >= 0.0)
        || memchr(g->failure, '\0', FMU_FAILURE_CAPACITY) == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: the state holds an invalid life-cycle state", fn);
        return MODEL_ERROR;
    }
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const ModelVariable *var = &MODEL_VARIABLES[i];
        if (var->type == MODEL_REAL && g->phase >= FMU_STEP_COMPLETE
            && ((var->causality == MODEL_OUTPUT && !g->failed) /* after a discard the
                                                                 * outputs are undefined */
                || var->causality == MODEL_PARAMETER)
            && !isfinite(values->real[var->index])) {
            model_format_real(a, sizeof a, values->real[var->index]);
            fmu_log(inst, MODEL_ERROR, "%s: state refused: %s %s = %s is not finite", fn,
                    var->causality == MODEL_OUTPUT ? "output" : "parameter", var->name, a);
            return MODEL_ERROR;
        }
        if (var->type == MODEL_BOOLEAN && values->boolean[var->index] != 0
            && values->boolean[var->index] != 1) {
            fmu_log(inst, MODEL_ERROR, "%s: state refused: Boolean %s = %d is not 0 or 1", fn,
                    var->name, values->boolean[var->index]);
            return MODEL_ERROR;
        }
    }
    for (i = 0; i < MODEL_N_STRING; i++)
        if (memchr(values->string[i], '\0', MODEL_STRING_CAPACITY) == NULL) {
            fmu_log(inst, MODEL_ERROR, "%s: state refused: a String value is not terminated",
                    fn);
            return MODEL_ERROR;
        }
    logger.log = model_sink;
    logger.env = inst;
    if (model_validate_state(data, values, g->phase >= FMU_STEP_COMPLETE, &logger) != MODEL_OK) {
        fmu_log(inst, MODEL_ERROR, "%s: the state is not a state of this FMU (see the message "
                "above); nothing was changed", fn);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

ModelStatus fmu_set_state(FmuInstance *inst, const char *fn, void *state)
{
    FmuStateBlock *s = own_block(inst, state);
    if (s == NULL) return not_own(inst, fn, state);
    if (fmu_require_phase(inst, fn, FMU_MASK(FMU_INSTANTIATED) | FMU_MASK(FMU_INITIALIZATION)
                                        | FMU_MASK(FMU_STEP_COMPLETE) | FMU_MASK(FMU_TERMINATED))
        != MODEL_OK)
        return MODEL_ERROR;
    if (validate_state(inst, fn, &s->g, &s->values, s->data) != MODEL_OK) return MODEL_ERROR;
    memcpy(&inst->g, &s->g, sizeof inst->g);
    memcpy(&inst->values, &s->values, sizeof inst->values);
    memcpy(inst->data, s->data, inst->data_size);
    return MODEL_OK;
}

ModelStatus fmu_free_state(FmuInstance *inst, const char *fn, void **state)
{
    FmuStateBlock *s;
    if (state == NULL || *state == NULL) return MODEL_OK; /* nothing to free (FMI 3.0) */
    s = own_block(inst, *state);
    if (s == NULL) return not_own(inst, fn, *state);
    if (s->prev) s->prev->next = s->next;
    else inst->states = s->next;
    if (s->next) s->next->prev = s->prev;
    s->magic = 0;
    inst->release(inst->alloc_env, s->data);
    inst->release(inst->alloc_env, s);
    *state = NULL;
    return MODEL_OK;
}

/* Serialized layout: a header of 48 bytes, then FmuGlueState, ModelValues, the model block.
 *   0  "IT2FMUST"  magic
 *   8  uint32      format version (FMU_SERIAL_VERSION)
 *  12  uint32      FMI version of the glue (2 or 3)
 *  16  uint64      total size in bytes
 *  24  uint64      token: FNV-1a 64 of the instantiation token and the three part sizes
 *  32  uint64      FNV-1a 64 checksum of the payload
 *  40  uint64      model block size
 * A state of another FMU, another build, another FMI version or a damaged one is refused. */
#define FMU_HEADER_SIZE 48
static const unsigned char SERIAL_MAGIC[8] = {'I', 'T', '2', 'F', 'M', 'U', 'S', 'T'};

static uint64_t fnv1a(uint64_t h, const void *bytes, size_t n)
{
    const unsigned char *p = (const unsigned char *)bytes;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static uint64_t build_token(size_t data_size)
{
    uint64_t sizes[3];
    uint64_t h = 14695981039346656037ULL;
    sizes[0] = sizeof(FmuGlueState);
    sizes[1] = sizeof(ModelValues);
    sizes[2] = data_size;
    h = fnv1a(h, MODEL_INSTANTIATION_TOKEN, strlen(MODEL_INSTANTIATION_TOKEN));
    return fnv1a(h, sizes, sizeof sizes);
}

size_t fmu_serialized_size(void)
{
    return FMU_HEADER_SIZE + sizeof(FmuGlueState) + sizeof(ModelValues) + model_data_size();
}

static void put32(unsigned char *p, uint32_t v) { memcpy(p, &v, 4); }
static void put64(unsigned char *p, uint64_t v) { memcpy(p, &v, 8); }
static uint32_t get32(const unsigned char *p) { uint32_t v; memcpy(&v, p, 4); return v; }
static uint64_t get64(const unsigned char *p) { uint64_t v; memcpy(&v, p, 8); return v; }

ModelStatus fmu_serialize(FmuInstance *inst, const char *fn, void *state, unsigned char *out,
                          size_t size)
{
    FmuStateBlock *s = own_block(inst, state);
    const size_t need = fmu_serialized_size();
    unsigned char *p;
    if (s == NULL) return not_own(inst, fn, state);
    if (out == NULL || size < need) {
        fmu_log(inst, MODEL_ERROR, "%s: the buffer holds %lu bytes; the state needs %lu", fn,
                (unsigned long)size, (unsigned long)need);
        return MODEL_ERROR;
    }
    memset(out, 0, need);
    p = out + FMU_HEADER_SIZE;
    memcpy(p, &s->g, sizeof s->g);
    p += sizeof s->g;
    memcpy(p, &s->values, sizeof s->values);
    p += sizeof s->values;
    memcpy(p, s->data, inst->data_size);
    memcpy(out, SERIAL_MAGIC, 8);
    put32(out + 8, FMU_SERIAL_VERSION);
    put32(out + 12, (uint32_t)inst->fmi_version);
    put64(out + 16, (uint64_t)need);
    put64(out + 24, build_token(inst->data_size));
    put64(out + 32, fnv1a(14695981039346656037ULL, out + FMU_HEADER_SIZE, need - FMU_HEADER_SIZE));
    put64(out + 40, (uint64_t)inst->data_size);
    return MODEL_OK;
}

ModelStatus fmu_deserialize(FmuInstance *inst, const char *fn, const unsigned char *in,
                            size_t size, void **state)
{
    const size_t need = fmu_serialized_size();
    FmuGlueState g;
    ModelValues values;
    FmuStateBlock *s;
    const unsigned char *p;
    void *model;
    ModelStatus valid;
    if (state == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: the FMUstate pointer is NULL", fn);
        return MODEL_ERROR;
    }
    if (in == NULL || size != need) {
        fmu_log(inst, MODEL_ERROR, "%s: %lu bytes given; a serialized state of this FMU has %lu",
                fn, (unsigned long)size, (unsigned long)need);
        return MODEL_ERROR;
    }
    if (memcmp(in, SERIAL_MAGIC, 8) != 0 || get32(in + 8) != FMU_SERIAL_VERSION
        || get64(in + 16) != (uint64_t)need) {
        fmu_log(inst, MODEL_ERROR, "%s: the bytes are not a serialized state of this FMU "
                "(header magic/version/size)", fn);
        return MODEL_ERROR;
    }
    if (get32(in + 12) != (uint32_t)inst->fmi_version
        || get64(in + 24) != build_token(inst->data_size)
        || get64(in + 40) != (uint64_t)inst->data_size) {
        fmu_log(inst, MODEL_ERROR, "%s: the state was serialized by another FMU, build or FMI "
                "version (token differs)", fn);
        return MODEL_ERROR;
    }
    if (get64(in + 32) != fnv1a(14695981039346656037ULL, in + FMU_HEADER_SIZE,
                                need - FMU_HEADER_SIZE)) {
        fmu_log(inst, MODEL_ERROR, "%s: the serialized state is damaged (checksum)", fn);
        return MODEL_ERROR;
    }
    p = in + FMU_HEADER_SIZE;
    memcpy(&g, p, sizeof g);
    memcpy(&values, p + sizeof g, sizeof values);
    model = inst->allocate(inst->alloc_env, inst->data_size > 0 ? inst->data_size : 1, 1);
    if (model == NULL) {
        fmu_log(inst, MODEL_ERROR, "%s: out of memory", fn);
        return MODEL_ERROR;
    }
    memcpy(model, p + sizeof g + sizeof values, inst->data_size);
    valid = validate_state(inst, fn, &g, &values, model);
    inst->release(inst->alloc_env, model);
    if (valid != MODEL_OK) return MODEL_ERROR;
    /* *FMUstate: a state this instance made is overwritten (as Reference-FMUs reuse it);
     * anything else (NULL, or a pointer this instance never made: FMI 2.0 section 2.1.8 has
     * deserialize construct a copy and return the pointer to it, FMI 3.0 likewise) gets a
     * new state, the pointer never dereferenced. */
    s = *state != NULL ? own_block(inst, *state) : NULL;
    if (s == NULL) {
        s = new_block(inst);
        if (s == NULL) {
            fmu_log(inst, MODEL_ERROR, "%s: out of memory", fn);
            return MODEL_ERROR;
        }
    }
    memcpy(&s->g, &g, sizeof g);
    memcpy(&s->values, &values, sizeof values);
    memcpy(s->data, p + sizeof g + sizeof values, inst->data_size);
    *state = s;
    return MODEL_OK;
}
