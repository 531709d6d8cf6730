/* fmi2_python_slave.c - FMI 2.0 co-simulation export of a Python slave (pythonfmu's Fmi2Slave):
 * the FMI glue. The interpreter embedding is fmi2_python_slave_python.c; what both share is in
 * fmi2_python_slave.h.
 *
 * This project's own replacement of pythonfmu 0.7.0's export library. Compiled once per FMU
 * by fmu_export/python_export_library.py into binaries/linux64/<modelIdentifier>.so with:
 *
 *   PYSLAVE_CLASS       "<modelIdentifier>"  the slave class (defined in the slave module)
 *   PYSLAVE_LIBPYTHON   "<LIBDIR>/libpython3.X.so.1.0" of the build's interpreter
 *   PYSLAVE_SONAME      "libpython3.X.so.1.0"
 *   PYSLAVE_PY_VERSION  "3.X"                the CPython minor version the FMU is built for
 *
 * The slave module is named by the first line of <resources>/slavemodule.txt; the slave class
 * is constructed as PYSLAVE_CLASS(instance_name=..., resources=..., visible=...) and driven by
 * its pythonfmu methods (setup_experiment, enter/exit_initialization_mode, do_step, terminate,
 * get_/set_real/integer/boolean/string, _get_fmu_state/_set_fmu_state,
 * _fmu_state_to_bytes/_fmu_state_from_bytes, _get_log_queue) and read for two attributes the
 * project's slaves have (fmu_export/pythonfmu_adapter.py): `failed` (a latched failure) and
 * `phase` (its life-cycle state, read back after fmi2SetFMUstate).
 *
 * Status and flags (the same as the native FMUs' instance core, fmu_instance.c, answers)
 * --------------------------------------------------------------------------------------
 * - The life cycle is checked here first: setupExperiment and enterInitializationMode only
 *   when instantiated, exitInitializationMode only in initialization mode, doStep and
 *   terminate only after initialization (step complete), sets not after terminate; a call out
 *   of order is fmi2Error and changes nothing. A failing exitInitializationMode (a bad
 *   parameter) is fmi2Error and leaves the instance in an error state where only fmi2Reset and
 *   fmi2FreeInstance are accepted.
 * - doStep returns fmi2OK when the slave's do_step returns True, fmi2Discard when it returns
 *   False (a model failure, latched by the slave: every later step is a discard too); a
 *   currentCommunicationPoint that is not finite is fmi2Error (a discard once failed).
 * - fmi2GetBooleanStatus(fmi2Terminated) is true after a latched failure (the slave's `failed`,
 *   or for another slave a doStep that returned fmi2Discard): the FMU cannot go on, the host
 *   should stop. fmi2GetStatus(fmi2DoStepStatus) answers fmi2Discard then, else fmi2OK;
 *   fmi2GetRealStatus(fmi2LastSuccessfulTime) the end of the last successful step;
 *   fmi2GetStringStatus(fmi2PendingStatus) "" (doStep is synchronous: never fmi2Pending);
 *   every other kind is fmi2Discard.
 *
 * Errors
 * ------
 * A Python exception becomes fmi2Error with a message on the host's logger and on stderr
 * (fmi2_python_slave_python.c, report_exception). A failed call leaves the instance as it was
 * and usable. fmi2Instantiate returns NULL only after saying why (a NULL or another FMU's
 * GUID, a resource location that is not a local file: URI, no usable interpreter, the slave
 * failing to import or construct).
 *
 * FMU states
 * ----------
 * Each state holds a reference to what the slave's _get_fmu_state returned; the instance keeps
 * a list of its states, and fmi2FreeInstance frees those the host did not free. A serialized
 * state is the slave's _fmu_state_to_bytes; fmi2SerializeFMUstate accepts any buffer at least
 * as large (the rest is zero-filled), and fmi2DeSerializeFMUstate ignores trailing zero bytes.
 */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2_python_slave.h"

static char *dup_string(const Instance *in, const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = mem_alloc(in->alloc, n);
    if (d) memcpy(d, s, n);
    return d;
}

/* Report a message on the host's logger and, when to_stderr, on stderr too. The logger gets
 * the finished text as its format with every '%' doubled: printf-style hosts print it as is,
 * and hosts that do not format (fmpy's ctypes loggers ignore the variadic part) still get the
 * text, never a bare "%s". */
void report(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
            fmi2Status status, const char *category, int to_stderr, const char *fmt, ...)
{
    char msg[MSG_LEN];
    char escaped[2 * MSG_LEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    size_t k = 0;
    for (const char *p = msg; *p && k + 2 < sizeof escaped; p++) {
        if (*p == '%') escaped[k++] = '%';
        escaped[k++] = *p;
    }
    escaped[k] = '\0';
    if (logger) logger(env, name ? name : "?", status, category, escaped);
    if (to_stderr || !logger) {
        fprintf(stderr, "%s [%s]: %s\n", PYSLAVE_CLASS, name ? name : "?", msg);
        fflush(stderr);
    }
}

/* ------------------------------------------------------------------ entering and leaving */

static Instance *checked(fmi2Component c, const char *fmi)
{
    Instance *in = (Instance *)c;
    if (!in || in->magic != INSTANCE_MAGIC) {
        fprintf(stderr, "%s: %s called with an invalid instance %p\n", PYSLAVE_CLASS, fmi, c);
        return NULL;
    }
    return in;
}

/* Enter a call: the instance checked, the interpreter alive, the GIL taken. */
#define ENTER(fmi)                                                                             \
    Instance *in = checked(c, fmi);                                                            \
    if (!in) return fmi2Error;                                                                 \
    if (!interpreter_alive(in)) {                                                              \
        LOG_ERROR(in, "%s: the Python interpreter has been finalised by the host", fmi);       \
        return fmi2Error;                                                                      \
    }                                                                                          \
    int gil_ = in->py.GILEnsure()

#define LEAVE(status)                                                                          \
    do {                                                                                       \
        fmi2Status leave_ = (status); /* evaluated with the GIL held */                        \
        drain_log(in);                                                                         \
        in->py.GILRelease(gil_);                                                               \
        return leave_;                                                                         \
    } while (0)

/* ------------------------------------------------------------------ the life cycle */

static const char *const PHASE_NAMES[] = {"instantiated", "initialization mode",
                                          "step complete", "terminated", "error"};
#define PHASE_MASK(p) (1u << (p))
#define ALL_BUT_ERROR                                                                          \
    (PHASE_MASK(PHASE_INSTANTIATED) | PHASE_MASK(PHASE_INITIALIZATION) |                      \
     PHASE_MASK(PHASE_STEP_COMPLETE) | PHASE_MASK(PHASE_TERMINATED))

/* 1 when the instance's phase is in mask, else 0 after logging why (as fmu_instance.c's
 * fmu_require_phase says it). */
static int phase_allows(Instance *in, const char *fmi, unsigned int mask)
{
    if (mask & PHASE_MASK(in->phase)) return 1;
    LOG_ERROR(in, "%s is not allowed in state '%s'%s", fmi, PHASE_NAMES[in->phase],
              in->phase == PHASE_ERROR ? " (after an error only fmi2Reset and "
                                         "fmi2FreeInstance are allowed)" : "");
    return 0;
}

/* The slave's own life-cycle state (its `phase`, after fmi2SetFMUstate restored one); the
 * glue's phase stays when the slave has none it knows. GIL held. */
static void phase_from_slave(Instance *in)
{
    static const char *const names[4] = {"instantiated", "initialization", "running",
                                         "terminated"};
    char text[32];
    slave_text(in, "phase", text, sizeof text);
    for (int i = 0; i < 4; i++)
        if (strcmp(text, names[i]) == 0) in->phase = (Phase)i;
}

/* A latched failure: the slave's `failed` (the project's slaves), else a doStep that returned
 * fmi2Discard since the last reset. GIL held. */
static int has_failed(Instance *in)
{
    int f = slave_flag(in, "failed");
    return f < 0 ? in->discarded : f;
}

/* A call without arguments and without a result, allowed in the phases of mask; on success the
 * instance moves to phase next (when next >= 0). */
static fmi2Status call_void(fmi2Component c, const char *fmi, const char *method,
                            unsigned int mask, int next)
{
    ENTER(fmi);
    if (!phase_allows(in, fmi, mask)) LEAVE(fmi2Error);
    PyObj *r = call_slave(in, fmi, method, NULL, 0);
    in->py.DecRef(r);
    if (r && next >= 0) in->phase = (Phase)next;
    LEAVE(r ? fmi2OK : fmi2Error);
}

/* ------------------------------------------------------------------ FMI: common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    Instance *in = checked(c, "fmi2SetDebugLogging");
    if (!in) return fmi2Error;
    in->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* file:///abs/path, file://localhost/abs/path, file:/abs/path or /abs/path -> /abs/path
 * (percent-decoded, no trailing slash). 0 on success. */
static int uri_to_path(const char *uri, char *out, size_t n)
{
    const char *p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0)
        p += 16;
    else if (strncmp(p, "file:///", 8) == 0)
        p += 7;
    else if (strncmp(p, "file:/", 6) == 0 && p[6] != '/')
        p += 5;
    else if (p[0] != '/')
        return -1;
    size_t k = 0;
    for (; *p; p++) {
        int ch = (unsigned char)*p;
        if (ch == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end || v <= 0) return -1;
            ch = (int)v;
            p += 2;
        }
        if (k + 1 >= n) return -1;
        out[k++] = (char)ch;
    }
    while (k > 1 && out[k - 1] == '/') k--;
    out[k] = '\0';
    return k ? 0 : -1;
}

/* The slave module's name from <resources>/slavemodule.txt (a dotted Python name). */

/* The instance's C memory: its strings, the blocks of the FMU states the host did not free
 * (their Python values are gone with release_python), the instance itself. */
static void free_instance_memory(Instance *in)
{
    fmi2CallbackFreeMemory release = in->release;
    in->magic = 0;
    while (in->states) {
        SlaveState *st = in->states;
        in->states = st->next;
        st->magic = 0;
        mem_free(release, st);
    }
    mem_free(release, in->name);
    mem_free(release, in->resources);
    mem_free(release, in);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    const char *name = instanceName ? instanceName : "?";
    if (fmuType != fmi2CoSimulation) {
        report(logger, env, name, fmi2Error, "logStatusError", 1,
               "fmi2Instantiate: %s is a co-simulation FMU; model exchange is not supported",
               PYSLAVE_CLASS);
        return NULL;
    }
    if (!fmuGUID) {
        report(logger, env, name, fmi2Error, "logStatusError", 1,
               "fmi2Instantiate: fmuGUID is NULL; give the guid of %s's modelDescription.xml",
               PYSLAVE_CLASS);
        return NULL;
    }
    char resources[PATH_LEN];
    if (!fmuResourceLocation ||
        uri_to_path(fmuResourceLocation, resources, sizeof resources) != 0) {
        report(logger, env, name, fmi2Error, "logStatusError", 1,
               "fmi2Instantiate: fmuResourceLocation %.1000s is not a file: URI of a local "
               "folder (file:///path/to/resources)",
               fmuResourceLocation ? fmuResourceLocation : "(NULL)");
        return NULL;
    }
    fmi2CallbackAllocateMemory alloc = functions ? functions->allocateMemory : NULL;
    Instance *in = mem_alloc(alloc, sizeof *in);
    if (!in) {
        report(logger, env, name, fmi2Error, "logStatusError", 1,
               "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(in, 0, sizeof *in);
    in->magic = INSTANCE_MAGIC;
    in->logger = logger;
    in->env = env;
    in->alloc = alloc;
    in->release = functions ? functions->freeMemory : NULL;
    in->logging_on = loggingOn ? 1 : 0;
    in->name = dup_string(in, name);
    in->resources = dup_string(in, resources);
    if (!in->name || !in->resources) {
        report(logger, env, name, fmi2Error, "logStatusError", 1,
               "fmi2Instantiate: out of memory");
        free_instance_memory(in);
        return NULL;
    }
    char err[MSG_LEN];
    if (find_interpreter(in, err, sizeof err) != 0) {
        LOG_ERROR(in, "fmi2Instantiate: %s", err);
        free_instance_memory(in);
        return NULL;
    }
    int gil = in->py.GILEnsure();
    int rc = create_slave(in, visible, fmuGUID);
    drain_log(in);
    in->py.GILRelease(gil);
    if (rc != 0) {
        release_python(in);
        free_instance_memory(in);
        return NULL;
    }
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = checked(c, "fmi2FreeInstance");
    if (!in) return;
    release_python(in);
    free_instance_memory(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER("fmi2SetupExperiment");
    if (!phase_allows(in, "fmi2SetupExperiment", PHASE_MASK(PHASE_INSTANTIATED)))
        LEAVE(fmi2Error);
    if (!isfinite(startTime)) { /* as the native FMUs' fmu_setup_experiment */
        LOG_ERROR(in, "fmi2SetupExperiment: startTime = %.17g is not finite", startTime);
        LEAVE(fmi2Error);
    }
    const PyApi *py = &in->py;
    PyObj *stop = stopTimeDefined ? py->FloatFromDouble(stopTime) : (py->IncRef(py->None), py->None);
    PyObj *tol = toleranceDefined ? py->FloatFromDouble(tolerance) : (py->IncRef(py->None), py->None);
    PyObj *args = tuple_of(py, 3, py->FloatFromDouble(startTime), stop, tol);
    PyObj *r = call_slave(in, "fmi2SetupExperiment", "setup_experiment", args, 3);
    py->DecRef(r);
    if (r) in->last_time = startTime;
    LEAVE(r ? fmi2OK : fmi2Error);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return call_void(c, "fmi2EnterInitializationMode", "enter_initialization_mode",
                     PHASE_MASK(PHASE_INSTANTIATED), PHASE_INITIALIZATION);
}

/* A bad parameter makes the slave's exit_initialization_mode raise: fmi2Error, and the instance
 * accepts only fmi2Reset and fmi2FreeInstance (as the native FMUs). */
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER("fmi2ExitInitializationMode");
    if (!phase_allows(in, "fmi2ExitInitializationMode", PHASE_MASK(PHASE_INITIALIZATION)))
        LEAVE(fmi2Error);
    PyObj *r = call_slave(in, "fmi2ExitInitializationMode", "exit_initialization_mode", NULL, 0);
    in->py.DecRef(r);
    in->phase = r ? PHASE_STEP_COMPLETE : PHASE_ERROR;
    LEAVE(r ? fmi2OK : fmi2Error);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return call_void(c, "fmi2Terminate", "terminate", PHASE_MASK(PHASE_STEP_COMPLETE),
                     PHASE_TERMINATED);
}

/* A new slave object replaces the old one (pythonfmu's semantics of reset: the freshly
 * instantiated state by construction); on failure the old one stays. */
fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER("fmi2Reset");
    PyObj *fresh = new_slave(in, "fmi2Reset");
    if (!fresh) LEAVE(fmi2Error);
    drain_log(in); /* the old object's pending messages */
    drop_hot_methods(in);
    in->py.DecRef(in->slave);
    in->slave = fresh;
    in->last_time = 0.0;
    in->phase = PHASE_INSTANTIATED;
    in->discarded = 0;
    LEAVE(fmi2OK);
}

/* ------------------------------------------------------------------ FMI: variables */

#define CHECK_ARRAYS(fmi, vr, nvr, value)                                                       \
    do {                                                                                       \
        Instance *chk_ = checked(c, fmi);                                                      \
        if (!chk_) return fmi2Error;                                                           \
        if ((nvr) == 0) return fmi2OK;                                                         \
        if (!(vr) || !(value)) {                                                               \
            LOG_ERROR(chk_, "%s: vr or value is NULL with nvr = %zu", fmi, (size_t)(nvr));     \
            return fmi2Error;                                                                  \
        }                                                                                      \
    } while (0)

static PyObj *vr_list(const PyApi *py, const fmi2ValueReference vr[], size_t nvr)
{
    PyObj *list = py->ListNew((PySsize)nvr);
    for (size_t i = 0; list && i < nvr; i++) {
        PyObj *o = py->LongFromLong((long)vr[i]);
        if (!o || py->ListSetItem(list, (PySsize)i, o) != 0) {
            py->DecRef(list);
            return NULL;
        }
    }
    return list;
}

/* slave.get_<type>(vrs) checked to be a sequence of nvr items: a new reference or NULL. */
static PyObj *get_values(Instance *in, const char *fmi, const char *method,
                         const fmi2ValueReference vr[], size_t nvr)
{
    const PyApi *py = &in->py;
    PyObj *seq = call_slave(in, fmi, method, tuple_of(py, 1, vr_list(py, vr, nvr), NULL, NULL),
                            1);
    if (!seq) return NULL;
    PySsize n = py->SeqSize(seq);
    if (n != (PySsize)nvr) {
        py->ErrClear();
        LOG_ERROR(in, "%s: %s.%s returned %ld values for %zu value references", fmi,
                  PYSLAVE_CLASS, method, (long)n, nvr);
        py->DecRef(seq);
        return NULL;
    }
    return seq;
}

/* Report a value of the result that does not convert (Python error pending). */
static void bad_value(Instance *in, const char *fmi, fmi2ValueReference vr, const char *type)
{
    char line[MSG_LEN / 2];
    take_exception(&in->py, line, sizeof line, NULL, 0, NULL);
    LOG_ERROR(in, "%s: the value of value reference %u is not a %s: %s", fmi, vr, type, line);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    CHECK_ARRAYS("fmi2GetReal", vr, nvr, value);
    ENTER("fmi2GetReal");
    const PyApi *py = &in->py;
    PyObj *seq = get_values(in, "fmi2GetReal", "get_real", vr, nvr);
    fmi2Status st = seq ? fmi2OK : fmi2Error;
    for (size_t i = 0; seq && i < nvr && st == fmi2OK; i++) {
        PyObj *o = py->SeqGetItem(seq, (PySsize)i);
        double d = o ? py->FloatAsDouble(o) : -1.0;
        py->DecRef(o);
        if (py->ErrOccurred()) {
            bad_value(in, "fmi2GetReal", vr[i], "Real");
            st = fmi2Error;
        } else {
            value[i] = d;
        }
    }
    py->DecRef(seq);
    LEAVE(st);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    CHECK_ARRAYS("fmi2GetInteger", vr, nvr, value);
    ENTER("fmi2GetInteger");
    const PyApi *py = &in->py;
    PyObj *seq = get_values(in, "fmi2GetInteger", "get_integer", vr, nvr);
    fmi2Status st = seq ? fmi2OK : fmi2Error;
    for (size_t i = 0; seq && i < nvr && st == fmi2OK; i++) {
        PyObj *o = py->SeqGetItem(seq, (PySsize)i);
        long v = o ? py->LongAsLong(o) : -1;
        py->DecRef(o);
        if (py->ErrOccurred()) {
            bad_value(in, "fmi2GetInteger", vr[i], "Integer");
            st = fmi2Error;
        } else if (v < INT_MIN || v > INT_MAX) {
            LOG_ERROR(in, "fmi2GetInteger: value reference %u = %ld is out of the range of "
                      "fmi2Integer [%d, %d]", vr[i], v, INT_MIN, INT_MAX);
            st = fmi2Error;
        } else {
            value[i] = (fmi2Integer)v;
        }
    }
    py->DecRef(seq);
    LEAVE(st);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    CHECK_ARRAYS("fmi2GetBoolean", vr, nvr, value);
    ENTER("fmi2GetBoolean");
    const PyApi *py = &in->py;
    PyObj *seq = get_values(in, "fmi2GetBoolean", "get_boolean", vr, nvr);
    fmi2Status st = seq ? fmi2OK : fmi2Error;
    for (size_t i = 0; seq && i < nvr && st == fmi2OK; i++) {
        PyObj *o = py->SeqGetItem(seq, (PySsize)i);
        int t = o ? py->IsTrue(o) : -1;
        py->DecRef(o);
        if (t < 0) {
            bad_value(in, "fmi2GetBoolean", vr[i], "Boolean");
            st = fmi2Error;
        } else {
            value[i] = t ? fmi2True : fmi2False;
        }
    }
    py->DecRef(seq);
    LEAVE(st);
}

/* The returned pointers stay valid until the next fmi2GetString or fmi2FreeInstance: the
 * instance keeps the result list (and so the str objects owning the UTF-8 buffers). */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    CHECK_ARRAYS("fmi2GetString", vr, nvr, value);
    ENTER("fmi2GetString");
    const PyApi *py = &in->py;
    PyObj *seq = get_values(in, "fmi2GetString", "get_string", vr, nvr);
    PyObj *strs = seq ? py->ListNew((PySsize)nvr) : NULL;
    fmi2Status st = strs ? fmi2OK : fmi2Error;
    for (size_t i = 0; strs && i < nvr && st == fmi2OK; i++) {
        PyObj *o = py->SeqGetItem(seq, (PySsize)i);
        PyObj *s = o ? py->Str(o) : NULL;
        py->DecRef(o);
        const char *t = s ? py->UnicodeAsUTF8(s) : NULL;
        if (!t) {
            py->DecRef(s);
            bad_value(in, "fmi2GetString", vr[i], "String");
            st = fmi2Error;
        } else {
            value[i] = t;
            py->ListSetItem(strs, (PySsize)i, s); /* steals s */
        }
    }
    py->DecRef(seq);
    if (st == fmi2OK) {
        py->DecRef(in->strings);
        in->strings = strs;
    } else {
        py->DecRef(strs);
    }
    LEAVE(st);
}

/* slave.set_<type>(vrs, values); values is a new list (stolen). */
static fmi2Status set_values(Instance *in, const char *fmi, const char *method,
                             const fmi2ValueReference vr[], size_t nvr, PyObj *values)
{
    const PyApi *py = &in->py;
    PyObj *args = values ? tuple_of(py, 2, vr_list(py, vr, nvr), values, NULL) : NULL;
    PyObj *r = call_slave(in, fmi, method, args, 2);
    py->DecRef(r);
    return r ? fmi2OK : fmi2Error;
}

#define SET_BODY(fmi, method, make)                                                            \
    CHECK_ARRAYS(fmi, vr, nvr, value);                                                         \
    ENTER(fmi);                                                                                \
    if (!phase_allows(in, fmi, ALL_BUT_ERROR)) LEAVE(fmi2Error);                               \
    const PyApi *py = &in->py;                                                                 \
    PyObj *list = py->ListNew((PySsize)nvr);                                                   \
    for (size_t i = 0; list && i < nvr; i++) {                                                 \
        PyObj *o = make;                                                                       \
        if (!o || py->ListSetItem(list, (PySsize)i, o) != 0) {                                 \
            py->DecRef(list);                                                                  \
            list = NULL;                                                                       \
        }                                                                                      \
    }                                                                                          \
    LEAVE(set_values(in, fmi, method, vr, nvr, list))

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    SET_BODY("fmi2SetReal", "set_real", py->FloatFromDouble(value[i]));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    SET_BODY("fmi2SetInteger", "set_integer", py->LongFromLong((long)value[i]));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    SET_BODY("fmi2SetBoolean", "set_boolean", py->BoolFromLong(value[i] ? 1 : 0));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    for (size_t i = 0; c && vr && value && i < nvr; i++) {
        if (!value[i]) {
            Instance *bad = checked(c, "fmi2SetString");
            if (bad) LOG_ERROR(bad, "fmi2SetString: value of value reference %u is NULL", vr[i]);
            return fmi2Error;
        }
    }
    SET_BODY("fmi2SetString", "set_string", py->UnicodeFromString(value[i]));
}

/* ------------------------------------------------------------------ FMI: FMU state */

static SlaveState *checked_state(Instance *in, fmi2FMUstate s, const char *fmi)
{
    SlaveState *st = (SlaveState *)s;
    if (!st || st->magic != STATE_MAGIC) {
        LOG_ERROR(in, "%s: %p is not an FMU state of this FMU", fmi, s);
        return NULL;
    }
    return st;
}

/* A new state block on the instance's list (its value still NULL), or NULL when out of memory. */
static SlaveState *new_state(Instance *in, PyObj *value)
{
    SlaveState *st = mem_alloc(in->alloc, sizeof *st);
    if (!st) return NULL;
    st->magic = STATE_MAGIC;
    st->value = value;
    st->prev = NULL;
    st->next = in->states;
    if (in->states) in->states->prev = st;
    in->states = st;
    return st;
}

/* *FMUstate: a new state, or (when it already holds one of ours) that state overwritten. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER("fmi2GetFMUstate");
    if (!FMUstate) {
        LOG_ERROR(in, "fmi2GetFMUstate: FMUstate is NULL");
        LEAVE(fmi2Error);
    }
    if (!phase_allows(in, "fmi2GetFMUstate", ALL_BUT_ERROR)) LEAVE(fmi2Error);
    PyObj *value = call_slave(in, "fmi2GetFMUstate", "_get_fmu_state", NULL, 0);
    if (!value) LEAVE(fmi2Error);
    SlaveState *st = (SlaveState *)*FMUstate;
    if (st && st->magic == STATE_MAGIC) {
        in->py.DecRef(st->value);
        st->value = value;
    } else {
        st = new_state(in, value);
        if (!st) {
            in->py.DecRef(value);
            LOG_ERROR(in, "fmi2GetFMUstate: out of memory");
            LEAVE(fmi2Error);
        }
        *FMUstate = st;
    }
    LEAVE(fmi2OK);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ENTER("fmi2SetFMUstate");
    SlaveState *st = checked_state(in, FMUstate, "fmi2SetFMUstate");
    if (!st || !phase_allows(in, "fmi2SetFMUstate", ALL_BUT_ERROR)) LEAVE(fmi2Error);
    in->py.IncRef(st->value);
    PyObj *args = tuple_of(&in->py, 1, st->value, NULL, NULL);
    PyObj *r = call_slave(in, "fmi2SetFMUstate", "_set_fmu_state", args, 1);
    in->py.DecRef(r);
    if (r) {
        phase_from_slave(in);
        in->discarded = 0;
    }
    LEAVE(r ? fmi2OK : fmi2Error);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER("fmi2FreeFMUstate");
    if (!FMUstate || !*FMUstate) LEAVE(fmi2OK);
    SlaveState *st = checked_state(in, *FMUstate, "fmi2FreeFMUstate");
    if (!st) LEAVE(fmi2Error);
    in->py.DecRef(st->value);
    st->magic = 0;
    if (st->prev)
        st->prev->next = st->next;
    else
        in->states = st->next;
    if (st->next) st->next->prev = st->prev;
    mem_free(in->release, st);
    *FMUstate = NULL;
    LEAVE(fmi2OK);
}

/* The serialised state: slave._fmu_state_to_bytes(state) (pythonfmu: JSON as UTF-8 bytes). */
static PyObj *state_bytes(Instance *in, const char *fmi, fmi2FMUstate FMUstate)
{
    SlaveState *st = checked_state(in, FMUstate, fmi);
    if (!st) return NULL;
    in->py.IncRef(st->value);
    PyObj *b = call_slave(in, fmi, "_fmu_state_to_bytes",
                          tuple_of(&in->py, 1, st->value, NULL, NULL), 1);
    char *data;
    PySsize n;
    if (b && in->py.BytesAsStringAndSize(b, &data, &n) != 0) {
        report_exception(in, "serialising the FMU state (_fmu_state_to_bytes must return bytes)");
        in->py.DecRef(b);
        return NULL;
    }
    return b;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    ENTER("fmi2SerializedFMUstateSize");
    if (!size) {
        LOG_ERROR(in, "fmi2SerializedFMUstateSize: size is NULL");
        LEAVE(fmi2Error);
    }
    PyObj *b = state_bytes(in, "fmi2SerializedFMUstateSize", FMUstate);
    char *data;
    PySsize n = 0;
    if (b) in->py.BytesAsStringAndSize(b, &data, &n);
    in->py.DecRef(b);
    if (b) *size = (size_t)n;
    LEAVE(b ? fmi2OK : fmi2Error);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    ENTER("fmi2SerializeFMUstate");
    PyObj *b = state_bytes(in, "fmi2SerializeFMUstate", FMUstate);
    char *data = NULL;
    PySsize n = 0;
    fmi2Status st = fmi2Error;
    if (b && in->py.BytesAsStringAndSize(b, &data, &n) == 0) {
        if (!serializedState || size < (size_t)n) {
            LOG_ERROR(in, "fmi2SerializeFMUstate: the buffer holds %zu bytes, the state needs "
                      "%zu (ask fmi2SerializedFMUstateSize)", serializedState ? size : 0,
                      (size_t)n);
        } else {
            memcpy(serializedState, data, (size_t)n);
            memset(serializedState + n, 0, size - (size_t)n);
            st = fmi2OK;
        }
    }
    in->py.DecRef(b);
    LEAVE(st);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    ENTER("fmi2DeSerializeFMUstate");
    const PyApi *py = &in->py;
    if (!FMUstate || (!serializedState && size) || size > (size_t)PTRDIFF_MAX) {
        LOG_ERROR(in, "fmi2DeSerializeFMUstate: bad arguments (state %p, %zu bytes, FMUstate %p)",
                  (const void *)serializedState, size, (void *)FMUstate);
        LEAVE(fmi2Error);
    }
    while (size && serializedState[size - 1] == 0) size--; /* a larger buffer's zero fill */
    PyObj *bytes = py->BytesFromStringAndSize(serializedState ? serializedState : "",
                                              (PySsize)size);
    PyObj *value = call_slave(in, "fmi2DeSerializeFMUstate", "_fmu_state_from_bytes",
                              tuple_of(py, 1, bytes, NULL, NULL), 1);
    if (!value) LEAVE(fmi2Error);
    SlaveState *st = new_state(in, value);
    if (!st) {
        py->DecRef(value);
        LOG_ERROR(in, "fmi2DeSerializeFMUstate: out of memory");
        LEAVE(fmi2Error);
    }
    *FMUstate = st;
    LEAVE(fmi2OK);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    Instance *in = checked(c, "fmi2GetDirectionalDerivative");
    if (in)
        LOG_ERROR(in, "fmi2GetDirectionalDerivative: not provided by this FMU "
                  "(providesDirectionalDerivative is false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMI: co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    Instance *in = checked(c, "fmi2SetRealInputDerivatives");
    if (in)
        LOG_ERROR(in, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs is "
                  "false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    Instance *in = checked(c, "fmi2GetRealOutputDerivatives");
    if (in)
        LOG_ERROR(in, "fmi2GetRealOutputDerivatives: not supported "
                  "(maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

/* do_step returns True (fmi2OK) or False (fmi2Discard); an exception is fmi2Error. */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER("fmi2DoStep");
    /* out of order before initialization and after terminate: refused by the slave (the
     * adapter's messages); after a failed initialization: here */
    if (!phase_allows(in, "fmi2DoStep", ALL_BUT_ERROR)) LEAVE(fmi2Error);
    /* a time that is not finite is the host's error (after a latched failure: the discard) */
    if (!isfinite(currentCommunicationPoint) && !has_failed(in)) {
        LOG_ERROR(in, "fmi2DoStep: currentCommunicationPoint = %.17g is not finite",
                  currentCommunicationPoint);
        LEAVE(fmi2Error);
    }
    const PyApi *py = &in->py;
    PyObj *args = tuple_of(py, 2, py->FloatFromDouble(currentCommunicationPoint),
                           py->FloatFromDouble(communicationStepSize), NULL);
    PyObj *r = call_slave(in, "fmi2DoStep", "do_step", args, 2);
    fmi2Status st = fmi2Error;
    if (r) {
        int t = py->IsTrue(r);
        if (t < 0)
            report_exception(in, "fmi2DoStep (truth value of do_step's result)");
        else
            st = t ? fmi2OK : fmi2Discard;
    }
    py->DecRef(r);
    if (st == fmi2OK) in->last_time = currentCommunicationPoint + communicationStepSize;
    if (st == fmi2Discard) in->discarded = 1;
    LEAVE(st);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *in = checked(c, "fmi2CancelStep");
    if (in) LOG_ERROR(in, "fmi2CancelStep: doStep never returns fmi2Pending here");
    return fmi2Error;
}

/* A status kind this FMU does not provide: fmi2Discard (logged when debug logging is on). */
static fmi2Status no_status(Instance *in, const char *fmi, int kind)
{
    if (in->logging_on)
        report(in->logger, in->env, in->name, fmi2Discard, "logStatusDiscard", 0,
               "%s: status kind %d is not provided (doStep is synchronous)", fmi, kind);
    return fmi2Discard;
}

/* The value pointer checked (fmi2Error when NULL), the instance checked. */
#define STATUS_ENTER(fmi)                                                                      \
    Instance *in = checked(c, fmi);                                                            \
    if (!in) return fmi2Error;                                                                 \
    if (!value) {                                                                              \
        LOG_ERROR(in, "%s: value is NULL", fmi);                                               \
        return fmi2Error;                                                                      \
    }

/* A latched failure as the host sees it, asked of the slave under the GIL. */
static int failed_now(Instance *in)
{
    if (!interpreter_alive(in)) return in->discarded;
    int g = in->py.GILEnsure();
    int f = has_failed(in);
    in->py.GILRelease(g);
    return f;
}

/* fmi2DoStepStatus: fmi2Discard after a latched failure, else fmi2OK (never pending). */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    STATUS_ENTER("fmi2GetStatus");
    if (s != fmi2DoStepStatus) return no_status(in, "fmi2GetStatus", (int)s);
    *value = failed_now(in) ? fmi2Discard : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    STATUS_ENTER("fmi2GetRealStatus");
    if (s != fmi2LastSuccessfulTime) return no_status(in, "fmi2GetRealStatus", (int)s);
    *value = in->last_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    STATUS_ENTER("fmi2GetIntegerStatus");
    return no_status(in, "fmi2GetIntegerStatus", (int)s);
}

/* fmi2Terminated: true after a latched failure (every later step would be a discard: the
 * host should stop), as the native FMUs answer. */
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    STATUS_ENTER("fmi2GetBooleanStatus");
    if (s != fmi2Terminated) return no_status(in, "fmi2GetBooleanStatus", (int)s);
    *value = failed_now(in) ? fmi2True : fmi2False;
    return fmi2OK;
}

/* fmi2PendingStatus: "" (no asynchronous step is ever pending). */
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    STATUS_ENTER("fmi2GetStringStatus");
    if (s != fmi2PendingStatus) return no_status(in, "fmi2GetStringStatus", (int)s);
    *value = "";
    return fmi2OK;
}
