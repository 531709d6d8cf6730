/* fmi2_python_slave.c - FMI 2.0 co-simulation export of a Python slave (pythonfmu's Fmi2Slave).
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
 * _fmu_state_to_bytes/_fmu_state_from_bytes, _get_log_queue).
 *
 * The interpreter
 * ---------------
 * - A process that already runs CPython (fmpy, libcosimpy, ecospy, any Python script) exports
 *   its C API in the global symbol scope: the library finds Py_IsInitialized there and uses
 *   that interpreter. It never initialises or finalises it.
 * - A process without Python (a C/C++ tool): the library dlopens libpython with RTLD_GLOBAL
 *   (the path recorded at build time, then the soname on the loader's search path) and starts
 *   the interpreter once, without signal handlers. It never finalises it either: the process
 *   exits with the interpreter alive, which is harmless (the OS reclaims everything). Finalising
 *   from a library destructor at exit is exactly what crashed pythonfmu's FMUs: the destructor
 *   runs after the host's own interpreter (or libc's exit machinery) has already torn down state
 *   it still touches, and the process dies with SIGABRT after its work is done.
 * - The library does not link libpython: the whole C API is reached through the function table
 *   PyApi resolved with dlsym. So the FMU loads in any host (no undefined symbols, no
 *   LD_PRELOAD), and a Python host whose executable embeds CPython statically never gets a
 *   second libpython loaded.
 * - Every FMI call takes the GIL with PyGILState_Ensure and gives it back with
 *   PyGILState_Release, so any host thread may call (one at a time per instance, as FMI says).
 *   Limitation: starting the interpreter is not guarded by a lock (no lock could span the
 *   separate FMU libraries of one process), so in a host without Python the first two
 *   fmi2Instantiate calls must not run at the same moment in two threads.
 *
 * Errors
 * ------
 * Every Python exception is caught here: it becomes fmi2Error (fmi2Discard when do_step returns
 * False) and a message on the host's logger and on stderr naming the call, the exception and,
 * for a failing start, what was needed and which interpreter was found; the traceback goes to
 * stderr, except for an exception whose class has a true attribute fmi_call_error (the
 * adapter's FmiCallError: a call the slave refuses as FMI prescribes), reported as its message
 * in one line. A failed call leaves the instance as it was and usable: nothing is latched here.
 * fmi2Instantiate returns NULL only after saying why.
 *
 * No global mutable state: the function table, the slave object and the buffers live in the
 * instance, allocated through the host's allocateMemory when it gives one.
 */
#define _GNU_SOURCE /* RTLD_DEFAULT */
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#if defined(__GLIBC__) && defined(__x86_64__)
/* glibc 2.34 moved dlopen/dlsym/dlerror into libc under new symbol versions; bind to the
 * original x86_64 versions, which every glibc has (in libdl before 2.34, which any host that
 * dlopens an FMU has loaded), so a build on a new system does not demand glibc >= 2.34.
 * Tested here on glibc 2.36 only. */
__asm__(".symver dlopen,dlopen@GLIBC_2.2.5");
__asm__(".symver dlsym,dlsym@GLIBC_2.2.5");
__asm__(".symver dlerror,dlerror@GLIBC_2.2.5");
#endif

#ifndef PYSLAVE_CLASS
#error "PYSLAVE_CLASS (the model identifier) must be defined"
#endif
#ifndef PYSLAVE_LIBPYTHON
#define PYSLAVE_LIBPYTHON ""
#endif
#ifndef PYSLAVE_SONAME
#define PYSLAVE_SONAME "libpython3.11.so.1.0"
#endif
#ifndef PYSLAVE_PY_VERSION
#define PYSLAVE_PY_VERSION "3.11"
#endif

#define INSTANCE_MAGIC 0x50795356u /* "PySV" */
#define STATE_MAGIC 0x50795354u    /* "PySt" */
#define MSG_LEN 4096
#define PATH_LEN 4096

/* ------------------------------------------------------------------ the CPython C API table */

typedef struct PyObj PyObj; /* opaque PyObject */
typedef ptrdiff_t PySsize;  /* Py_ssize_t */

typedef struct {
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    void *(*EvalSaveThread)(void);
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    const char *(*GetVersion)(void);
    int (*IsFinalizing)(void); /* optional (_Py_IsFinalizing) */
    PyObj *(*ImportModule)(const char *);
    PyObj *(*GetAttrString)(PyObj *, const char *);
    PyObj *(*Call)(PyObj *, PyObj *, PyObj *);
    PyObj *(*CallObject)(PyObj *, PyObj *);
    PyObj *(*Str)(PyObj *);
    int (*IsTrue)(PyObj *);
    PyObj *(*TupleNew)(PySsize);
    int (*TupleSetItem)(PyObj *, PySsize, PyObj *);
    PyObj *(*ListNew)(PySsize);
    int (*ListSetItem)(PyObj *, PySsize, PyObj *);
    int (*ListInsert)(PyObj *, PySsize, PyObj *);
    PySsize (*SeqSize)(PyObj *);
    PyObj *(*SeqGetItem)(PyObj *, PySsize);
    int (*SeqContains)(PyObj *, PyObj *);
    PyObj *(*DictNew)(void);
    int (*DictSetItemString)(PyObj *, const char *, PyObj *);
    PyObj *(*UnicodeFromString)(const char *);
    PyObj *(*UnicodeDecodeFS)(const char *);
    const char *(*UnicodeAsUTF8)(PyObj *);
    PyObj *(*UnicodeJoin)(PyObj *, PyObj *);
    PyObj *(*FloatFromDouble)(double);
    double (*FloatAsDouble)(PyObj *);
    PyObj *(*LongFromLong)(long);
    long (*LongAsLong)(PyObj *);
    PyObj *(*BoolFromLong)(long);
    PyObj *(*BytesFromStringAndSize)(const char *, PySsize);
    int (*BytesAsStringAndSize)(PyObj *, char **, PySsize *);
    PyObj *(*ErrOccurred)(void);
    void (*ErrFetch)(PyObj **, PyObj **, PyObj **);
    void (*ErrNormalize)(PyObj **, PyObj **, PyObj **);
    void (*ErrClear)(void);
    void (*IncRef)(PyObj *);
    void (*DecRef)(PyObj *); /* Py_DecRef accepts NULL */
    PyObj *(*SysGetObject)(const char *);
    PyObj *None;
} PyApi;

typedef struct {
    const char *name;
    size_t offset;
    int optional;
} PyApiEntry;

#define API(field, sym) {sym, offsetof(PyApi, field), 0}
static const PyApiEntry API_ENTRIES[] = {
    API(IsInitialized, "Py_IsInitialized"),
    API(InitializeEx, "Py_InitializeEx"),
    API(EvalSaveThread, "PyEval_SaveThread"),
    API(GILEnsure, "PyGILState_Ensure"),
    API(GILRelease, "PyGILState_Release"),
    API(GetVersion, "Py_GetVersion"),
    {"_Py_IsFinalizing", offsetof(PyApi, IsFinalizing), 1},
    API(ImportModule, "PyImport_ImportModule"),
    API(GetAttrString, "PyObject_GetAttrString"),
    API(Call, "PyObject_Call"),
    API(CallObject, "PyObject_CallObject"),
    API(Str, "PyObject_Str"),
    API(IsTrue, "PyObject_IsTrue"),
    API(TupleNew, "PyTuple_New"),
    API(TupleSetItem, "PyTuple_SetItem"),
    API(ListNew, "PyList_New"),
    API(ListSetItem, "PyList_SetItem"),
    API(ListInsert, "PyList_Insert"),
    API(SeqSize, "PySequence_Size"),
    API(SeqGetItem, "PySequence_GetItem"),
    API(SeqContains, "PySequence_Contains"),
    API(DictNew, "PyDict_New"),
    API(DictSetItemString, "PyDict_SetItemString"),
    API(UnicodeFromString, "PyUnicode_FromString"),
    API(UnicodeDecodeFS, "PyUnicode_DecodeFSDefault"),
    API(UnicodeAsUTF8, "PyUnicode_AsUTF8"),
    API(UnicodeJoin, "PyUnicode_Join"),
    API(FloatFromDouble, "PyFloat_FromDouble"),
    API(FloatAsDouble, "PyFloat_AsDouble"),
    API(LongFromLong, "PyLong_FromLong"),
    API(LongAsLong, "PyLong_AsLong"),
    API(BoolFromLong, "PyBool_FromLong"),
    API(BytesFromStringAndSize, "PyBytes_FromStringAndSize"),
    API(BytesAsStringAndSize, "PyBytes_AsStringAndSize"),
    API(ErrOccurred, "PyErr_Occurred"),
    API(ErrFetch, "PyErr_Fetch"),
    API(ErrNormalize, "PyErr_NormalizeException"),
    API(ErrClear, "PyErr_Clear"),
    API(IncRef, "Py_IncRef"),
    API(DecRef, "Py_DecRef"),
    API(SysGetObject, "PySys_GetObject"),
    API(None, "_Py_NoneStruct"),
};
#undef API

/* ------------------------------------------------------------------ instance and state */

typedef struct {
    uint32_t magic;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory alloc;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    int logging_on;
    char *name;      /* instance name */
    char *resources; /* resources folder (a path) */
    PyApi py;
    char interpreter[512]; /* which interpreter runs the slave, for messages */
    PyObj *slave;          /* the Fmi2Slave instance */
    PyObj *cls;            /* its class, for fmi2Reset */
    PyObj *kwargs;         /* the constructor's keyword arguments, for fmi2Reset */
    PyObj *strings;        /* the values of the last fmi2GetString (keeps the pointers valid) */
    PyObj *hot[4];         /* bound methods of HOT_METHODS, looked up once per slave object */
    fmi2Real last_time;    /* end of the last successful doStep */
} Instance;

typedef struct {
    uint32_t magic;
    PyObj *value; /* what _get_fmu_state returned */
} SlaveState;

static void *mem_alloc(fmi2CallbackAllocateMemory alloc, size_t n)
{
    return alloc ? alloc(n, 1) : calloc(n, 1);
}

static void mem_free(fmi2CallbackFreeMemory release, void *p)
{
    if (!p) return;
    if (release)
        release(p);
    else
        free(p);
}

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
static void report(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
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

static const char *category_of(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

#define LOG_ERROR(in, ...)                                                                     \
    report((in)->logger, (in)->env, (in)->name, fmi2Error, "logStatusError", 1, __VA_ARGS__)

/* The methods called at every communication step: their bound methods are cached. */
static const char *const HOT_METHODS[4] = {"do_step", "get_real", "set_real", "_get_log_queue"};

/* ------------------------------------------------------------------ finding the interpreter */

/* Fill the table from handle; 0 on success, else the missing symbol in err. */
static int api_resolve(PyApi *py, void *handle, char *err, size_t n)
{
    for (size_t i = 0; i < sizeof API_ENTRIES / sizeof API_ENTRIES[0]; i++) {
        void *sym = dlsym(handle, API_ENTRIES[i].name);
        if (!sym && !API_ENTRIES[i].optional) {
            snprintf(err, n, "the Python C API function %s is missing", API_ENTRIES[i].name);
            return -1;
        }
        /* POSIX guarantees that a dlsym result converts to a function pointer */
        memcpy((char *)py + API_ENTRIES[i].offset, &sym, sizeof sym);
    }
    return 0;
}

/* Find CPython: the host's when the process has one, else libpython loaded here. Starts the
 * interpreter when nobody has. 0 on success, else a full explanation in err. */
static int find_interpreter(Instance *in, char *err, size_t n)
{
    char why[MSG_LEN] = "";
    void *handle = NULL;
    const char *origin;
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        handle = RTLD_DEFAULT;
        origin = "the host process's CPython";
    } else {
        const char *paths[2] = {PYSLAVE_LIBPYTHON, PYSLAVE_SONAME};
        size_t used = 0;
        for (int i = 0; i < 2 && !handle; i++) {
            if (!paths[i][0]) continue;
            handle = dlopen(paths[i], RTLD_NOW | RTLD_GLOBAL);
            if (!handle) {
                const char *e = dlerror();
                int w = snprintf(why + used, sizeof why - used, "%s%s", used ? "; " : "",
                                 e ? e : paths[i]);
                if (w > 0) used += (size_t)w < sizeof why - used ? (size_t)w : 0;
            }
        }
        if (!handle) {
            snprintf(err, n,
                     "no Python interpreter: the host process has none and libpython could "
                     "not be loaded (%s). This FMU needs CPython %s with numpy; install "
                     "libpython%s or run the FMU from a Python %s process",
                     why, PYSLAVE_PY_VERSION, PYSLAVE_PY_VERSION, PYSLAVE_PY_VERSION);
            return -1;
        }
        origin = "libpython loaded by the FMU";
    }
    if (api_resolve(&in->py, handle, why, sizeof why) != 0) {
        snprintf(err, n, "%s (in %s)", why, origin);
        return -1;
    }
    const char *version = in->py.GetVersion();
    size_t vl = strlen(PYSLAVE_PY_VERSION);
    if (strncmp(version, PYSLAVE_PY_VERSION, vl) != 0 || version[vl] != '.') {
        snprintf(err, n,
                 "this FMU is built for CPython %s but %s is Python %.*s; run it from a "
                 "Python %s process (with numpy)",
                 PYSLAVE_PY_VERSION, origin, (int)strcspn(version, " "), version,
                 PYSLAVE_PY_VERSION);
        return -1;
    }
    int started = 0;
    if (!in->py.IsInitialized()) {
        /* No signal handlers: the host owns SIGINT. Never finalised (see the file comment). */
        in->py.InitializeEx(0);
        if (!in->py.IsInitialized()) {
            snprintf(err, n, "starting the Python %.20s interpreter (%s) failed", version,
                     origin);
            return -1;
        }
        in->py.EvalSaveThread(); /* release the GIL: every call takes it with GILEnsure */
        started = 1;
    }
    snprintf(in->interpreter, sizeof in->interpreter, "Python %.60s (%s%s)", version, origin,
             started ? ", started by the FMU" : "");
    for (char *c = in->interpreter; *c; c++)
        if (*c == '\n') *c = ' ';
    return 0;
}

/* ------------------------------------------------------------------ Python helpers */

/* sys.prefix and sys.path as a short text, for messages about imports. GIL held. */
static void describe_sys(const PyApi *py, char *out, size_t n)
{
    const char *parts[3] = {"prefix", "executable", "path"};
    size_t used = 0;
    out[0] = '\0';
    for (int i = 0; i < 3; i++) {
        PyObj *o = py->SysGetObject(parts[i]); /* borrowed */
        PyObj *s = o ? py->Str(o) : NULL;
        const char *t = s ? py->UnicodeAsUTF8(s) : NULL;
        int w = snprintf(out + used, n - used, "%ssys.%s = %.1200s", i ? ", " : "", parts[i],
                         t ? t : "?");
        py->DecRef(s);
        if (!t) py->ErrClear();
        if (w < 0 || (size_t)w >= n - used) break;
        used += (size_t)w;
    }
}

/* Whether the exception's class says it is an expected refusal of a call (a true class
 * attribute fmi_call_error, as the adapter's FmiCallError has): its message alone is the
 * report, without type or traceback. GIL held; leaves no exception pending. */
static int is_call_error(const PyApi *py, PyObj *type)
{
    PyObj *flag = type ? py->GetAttrString(type, "fmi_call_error") : NULL;
    int yes = flag ? py->IsTrue(flag) == 1 : 0;
    py->DecRef(flag);
    py->ErrClear();
    return yes;
}

/* The pending exception as "Type: message" (one line) and, when tb is given, its full
 * traceback; for an expected refusal (is_call_error, then *expected = 1 when expected is
 * given) the message alone and no traceback. Clears the exception. GIL held. */
static void take_exception(const PyApi *py, char *line, size_t n, char *tb, size_t tbn,
                           int *expected)
{
    PyObj *type = NULL, *value = NULL, *trace = NULL;
    line[0] = '\0';
    if (tb && tbn) tb[0] = '\0';
    if (expected) *expected = 0;
    if (!py->ErrOccurred()) {
        snprintf(line, n, "the call failed without a Python exception");
        return;
    }
    py->ErrFetch(&type, &value, &trace);
    py->ErrNormalize(&type, &value, &trace);
    if (is_call_error(py, type)) {
        if (expected) *expected = 1;
        PyObj *s = value ? py->Str(value) : NULL;
        const char *t = s ? py->UnicodeAsUTF8(s) : NULL;
        snprintf(line, n, "%s", t ? t : "the call is not allowed");
        py->DecRef(s);
        py->ErrClear();
        py->DecRef(type);
        py->DecRef(value);
        py->DecRef(trace);
        return;
    }
    PyObj *mod = py->ImportModule("traceback");
    const char *funcs[2] = {"format_exception_only", "format_exception"};
    char *outs[2] = {line, tb};
    size_t sizes[2] = {n, tbn};
    for (int k = 0; k < 2 && mod; k++) {
        if (!outs[k] || !sizes[k]) continue;
        PyObj *f = py->GetAttrString(mod, funcs[k]);
        PyObj *args = py->TupleNew(k ? 3 : 2);
        PyObj *items[3] = {type ? type : py->None, value ? value : py->None,
                           trace ? trace : py->None};
        PyObj *res = NULL;
        if (f && args) {
            for (int j = 0; j < (k ? 3 : 2); j++) {
                py->IncRef(items[j]);
                py->TupleSetItem(args, j, items[j]);
            }
            res = py->CallObject(f, args);
        }
        PyObj *sep = py->UnicodeFromString("");
        PyObj *joined = res && sep ? py->UnicodeJoin(sep, res) : NULL;
        const char *text = joined ? py->UnicodeAsUTF8(joined) : NULL;
        if (text) {
            snprintf(outs[k], sizes[k], "%s", text);
            if (k == 0) { /* one line: drop the trailing newline */
                size_t l = strlen(outs[k]);
                while (l && (outs[k][l - 1] == '\n' || outs[k][l - 1] == ' ')) outs[k][--l] = 0;
            }
        }
        py->DecRef(joined);
        py->DecRef(sep);
        py->DecRef(res);
        py->DecRef(args);
        py->DecRef(f);
        py->ErrClear();
    }
    py->DecRef(mod);
    py->ErrClear();
    if (!line[0]) { /* traceback unusable: at least the exception's str */
        PyObj *s = value ? py->Str(value) : NULL;
        const char *t = s ? py->UnicodeAsUTF8(s) : NULL;
        snprintf(line, n, "%s", t ? t : "unknown Python error");
        py->DecRef(s);
        py->ErrClear();
    }
    py->DecRef(type);
    py->DecRef(value);
    py->DecRef(trace);
}

/* Log the pending exception of a failed call (logger + stderr, with the traceback on stderr;
 * an expected refusal, is_call_error, as one line on both). */
static void report_exception(Instance *in, const char *what)
{
    char line[MSG_LEN / 2];
    char tb[MSG_LEN * 2];
    int expected;
    take_exception(&in->py, line, sizeof line, tb, sizeof tb, &expected);
    report(in->logger, in->env, in->name, fmi2Error, "logStatusError", expected,
           "%s failed: %s", what, line);
    if (expected) return;
    fprintf(stderr, "%s [%s]: %s failed (%s):\n%s", PYSLAVE_CLASS, in->name, what,
            in->interpreter, tb[0] ? tb : line);
    fflush(stderr);
}

/* Forward and empty the slave's log queue (pythonfmu LogMsg: status, category, msg). Messages
 * with status ok are forwarded only when debug logging is on. GIL held. */
static PyObj *slave_method(Instance *in, const char *method);

static void drain_log(Instance *in)
{
    const PyApi *py = &in->py;
    if (!in->slave) return;
    PyObj *get = slave_method(in, "_get_log_queue");
    PyObj *queue = get ? py->CallObject(get, NULL) : NULL;
    py->DecRef(get);
    PySsize n = queue ? py->SeqSize(queue) : -1;
    for (PySsize i = 0; i < n; i++) {
        PyObj *item = py->SeqGetItem(queue, i);
        PyObj *st = item ? py->GetAttrString(item, "status") : NULL;
        PyObj *cat = item ? py->GetAttrString(item, "category") : NULL;
        PyObj *msg = item ? py->GetAttrString(item, "msg") : NULL;
        long status = st ? py->LongAsLong(st) : (long)fmi2Error;
        if (py->ErrOccurred() || status < fmi2OK || status > fmi2Fatal) {
            py->ErrClear();
            status = fmi2Error;
        }
        PyObj *cat_s = cat ? py->Str(cat) : NULL;
        PyObj *msg_s = msg ? py->Str(msg) : NULL;
        const char *c = cat_s ? py->UnicodeAsUTF8(cat_s) : NULL;
        const char *m = msg_s ? py->UnicodeAsUTF8(msg_s) : NULL;
        py->ErrClear();
        if (status != fmi2OK || in->logging_on)
            report(in->logger, in->env, in->name, (fmi2Status)status,
                   c ? c : category_of((fmi2Status)status), 0, "%s",
                   m ? m : "(a log message that could not be read)");
        py->DecRef(msg_s);
        py->DecRef(cat_s);
        py->DecRef(msg);
        py->DecRef(cat);
        py->DecRef(st);
        py->DecRef(item);
    }
    if (n > 0) {
        PyObj *clear = py->GetAttrString(queue, "clear");
        PyObj *r = clear ? py->CallObject(clear, NULL) : NULL;
        py->DecRef(r);
        py->DecRef(clear);
    }
    py->DecRef(queue);
    py->ErrClear();
}

/* A tuple of n new references (stolen; NULL items make the whole tuple NULL). GIL held. */
static PyObj *tuple_of(const PyApi *py, int n, PyObj *a, PyObj *b, PyObj *c)
{
    PyObj *items[3] = {a, b, c};
    PyObj *t = py->TupleNew(n);
    for (int i = 0; i < n; i++) {
        if (!items[i] || !t) {
            for (int j = i; j < n; j++) py->DecRef(items[j]);
            py->DecRef(t);
            return NULL;
        }
        py->TupleSetItem(t, i, items[i]);
    }
    return t;
}

/* slave.<method>(*args): a new reference, or NULL after reporting. args is stolen (NULL with
 * nargs > 0 means building the arguments failed). GIL held. */
static PyObj *call_slave(Instance *in, const char *fmi, const char *method, PyObj *args,
                         int nargs)
{
    const PyApi *py = &in->py;
    PyObj *r = NULL;
    if (nargs == 0 || args) {
        PyObj *m = slave_method(in, method);
        r = m ? py->CallObject(m, args) : NULL;
        py->DecRef(m);
        py->DecRef(args);
    }
    if (!r) {
        char what[160];
        snprintf(what, sizeof what, "%s (%s.%s)", fmi, PYSLAVE_CLASS, method);
        report_exception(in, what);
    }
    return r;
}

/* slave.<method> as a new reference (NULL with an exception pending); the bound methods of
 * HOT_METHODS are looked up once per slave object. GIL held. */
static PyObj *slave_method(Instance *in, const char *method)
{
    for (int i = 0; i < 4; i++) {
        if (strcmp(method, HOT_METHODS[i]) != 0) continue;
        if (!in->hot[i]) in->hot[i] = in->py.GetAttrString(in->slave, method);
        if (in->hot[i]) in->py.IncRef(in->hot[i]);
        return in->hot[i];
    }
    return in->py.GetAttrString(in->slave, method);
}

/* Forget the cached bound methods (the slave object changes or goes). GIL held. */
static void drop_hot_methods(Instance *in)
{
    for (int i = 0; i < 4; i++) {
        in->py.DecRef(in->hot[i]);
        in->hot[i] = NULL;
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

static int interpreter_alive(const Instance *in)
{
    return in->py.IsInitialized() && !(in->py.IsFinalizing && in->py.IsFinalizing());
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

/* A call without arguments and without a result. */
static fmi2Status call_void(fmi2Component c, const char *fmi, const char *method)
{
    ENTER(fmi);
    PyObj *r = call_slave(in, fmi, method, NULL, 0);
    in->py.DecRef(r);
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
static int read_module_name(const char *resources, char *out, size_t n, char *err, size_t en)
{
    char path[PATH_LEN + 32];
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, en, "cannot read %.3000s (the FMU's resources are incomplete)", path);
        return -1;
    }
    char *line = fgets(out, (int)n, f);
    fclose(f);
    if (!line) {
        snprintf(err, en, "%.3000s is empty", path);
        return -1;
    }
    size_t l = strcspn(out, "\r\n");
    out[l] = '\0';
    for (size_t i = 0; i < l; i++) {
        char ch = out[i];
        int ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || ch == '_' ||
                 ch == '.' || (i > 0 && ch >= '0' && ch <= '9');
        if (!ok) {
            snprintf(err, en, "%.3000s names %.100s, not a Python module name", path, out);
            return -1;
        }
    }
    if (!l) {
        snprintf(err, en, "%.3000s is empty", path);
        return -1;
    }
    return 0;
}

/* Construct the slave: self.slave, self.cls, self.kwargs. GIL held. 0 on success. */
static int create_slave(Instance *in, fmi2Boolean visible, const char *guid)
{
    const PyApi *py = &in->py;
    char module_name[256], err[MSG_LEN], sysinfo[MSG_LEN / 2];
    if (read_module_name(in->resources, module_name, sizeof module_name, err, sizeof err)) {
        LOG_ERROR(in, "fmi2Instantiate: %s", err);
        return -1;
    }
    /* the resources folder first on sys.path, once (the FMU's own pythonfmu and packages) */
    PyObj *path = py->SysGetObject("path"); /* borrowed */
    PyObj *res = py->UnicodeDecodeFS(in->resources);
    int has = path && res ? py->SeqContains(path, res) : -1;
    if (has == 0) has = py->ListInsert(path, 0, res) == 0 ? 1 : -1;
    py->DecRef(res);
    if (has < 0) {
        report_exception(in, "fmi2Instantiate: adding the resources folder to sys.path");
        return -1;
    }
    PyObj *mod = py->ImportModule(module_name);
    if (!mod) {
        char line[MSG_LEN / 2], tb[MSG_LEN * 2];
        take_exception(py, line, sizeof line, tb, sizeof tb, NULL);
        describe_sys(py, sysinfo, sizeof sysinfo);
        report(in->logger, in->env, in->name, fmi2Error, "logStatusError", 1,
               "fmi2Instantiate: importing the slave module %s from %s failed: %s. The FMU "
               "needs numpy importable by the interpreter it runs in, which is %s, %s. "
               "(In a host without Python of its own, set PYTHONPATH to a site-packages "
               "folder holding numpy.)",
               module_name, in->resources, line, in->interpreter, sysinfo);
        fprintf(stderr, "%s", tb);
        return -1;
    }
    in->cls = py->GetAttrString(mod, PYSLAVE_CLASS);
    py->DecRef(mod);
    if (!in->cls) {
        report_exception(in, "fmi2Instantiate: finding the slave class " PYSLAVE_CLASS);
        return -1;
    }
    in->kwargs = py->DictNew();
    PyObj *v[3] = {py->UnicodeFromString(in->name), py->UnicodeDecodeFS(in->resources),
                   py->BoolFromLong(visible ? 1 : 0)};
    const char *keys[3] = {"instance_name", "resources", "visible"};
    int bad = !in->kwargs;
    for (int i = 0; i < 3; i++) {
        bad = bad || !v[i] || py->DictSetItemString(in->kwargs, keys[i], v[i]) != 0;
        py->DecRef(v[i]);
    }
    PyObj *empty = bad ? NULL : py->TupleNew(0);
    in->slave = empty ? py->Call(in->cls, empty, in->kwargs) : NULL;
    py->DecRef(empty);
    if (!in->slave) {
        report_exception(in, "fmi2Instantiate: constructing " PYSLAVE_CLASS);
        return -1;
    }
    /* the project's slaves carry the build's GUID (fmu_guid): refuse another FMU's GUID */
    PyObj *expected = py->GetAttrString(in->cls, "fmu_guid");
    const char *e = expected && expected != py->None ? py->UnicodeAsUTF8(expected) : NULL;
    py->ErrClear();
    int mismatch = e && guid && strcmp(e, guid) != 0;
    if (mismatch)
        LOG_ERROR(in, "fmi2Instantiate: fmuGUID %s does not match this FMU's GUID %s", guid, e);
    py->DecRef(expected);
    return mismatch ? -1 : 0;
}

static void release_python(Instance *in)
{
    if (!in->py.DecRef || !interpreter_alive(in)) return; /* never touch a dead interpreter */
    int g = in->py.GILEnsure();
    drop_hot_methods(in);
    in->py.DecRef(in->strings);
    in->py.DecRef(in->slave);
    in->py.DecRef(in->kwargs);
    in->py.DecRef(in->cls);
    in->strings = in->slave = in->kwargs = in->cls = NULL;
    in->py.GILRelease(g);
}

static void free_instance_memory(Instance *in)
{
    fmi2CallbackFreeMemory release = in->release;
    in->magic = 0;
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
    return call_void(c, "fmi2EnterInitializationMode", "enter_initialization_mode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return call_void(c, "fmi2ExitInitializationMode", "exit_initialization_mode");
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return call_void(c, "fmi2Terminate", "terminate");
}

/* A new slave object replaces the old one (pythonfmu's semantics of reset: the freshly
 * instantiated state by construction); on failure the old one stays. */
fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER("fmi2Reset");
    const PyApi *py = &in->py;
    PyObj *empty = py->TupleNew(0);
    PyObj *fresh = empty ? py->Call(in->cls, empty, in->kwargs) : NULL;
    py->DecRef(empty);
    if (!fresh) {
        report_exception(in, "fmi2Reset (constructing " PYSLAVE_CLASS ")");
        LEAVE(fmi2Error);
    }
    drain_log(in); /* the old object's pending messages */
    drop_hot_methods(in);
    py->DecRef(in->slave);
    in->slave = fresh;
    in->last_time = 0.0;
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

/* *FMUstate: a new state, or (when it already holds one of ours) that state overwritten. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER("fmi2GetFMUstate");
    if (!FMUstate) {
        LOG_ERROR(in, "fmi2GetFMUstate: FMUstate is NULL");
        LEAVE(fmi2Error);
    }
    PyObj *value = call_slave(in, "fmi2GetFMUstate", "_get_fmu_state", NULL, 0);
    if (!value) LEAVE(fmi2Error);
    SlaveState *st = (SlaveState *)*FMUstate;
    if (st && st->magic == STATE_MAGIC) {
        in->py.DecRef(st->value);
    } else {
        st = mem_alloc(in->alloc, sizeof *st);
        if (!st) {
            in->py.DecRef(value);
            LOG_ERROR(in, "fmi2GetFMUstate: out of memory");
            LEAVE(fmi2Error);
        }
        st->magic = STATE_MAGIC;
        *FMUstate = st;
    }
    st->value = value;
    LEAVE(fmi2OK);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ENTER("fmi2SetFMUstate");
    SlaveState *st = checked_state(in, FMUstate, "fmi2SetFMUstate");
    if (!st) LEAVE(fmi2Error);
    in->py.IncRef(st->value);
    PyObj *args = tuple_of(&in->py, 1, st->value, NULL, NULL);
    PyObj *r = call_slave(in, "fmi2SetFMUstate", "_set_fmu_state", args, 1);
    in->py.DecRef(r);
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
        if (!serializedState || (size_t)n != size) {
            LOG_ERROR(in, "fmi2SerializeFMUstate: the buffer holds %zu bytes, the state needs "
                      "%zu (ask fmi2SerializedFMUstateSize)", serializedState ? size : 0,
                      (size_t)n);
        } else {
            memcpy(serializedState, data, (size_t)n);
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
    PyObj *bytes = py->BytesFromStringAndSize(serializedState ? serializedState : "",
                                              (PySsize)size);
    PyObj *value = call_slave(in, "fmi2DeSerializeFMUstate", "_fmu_state_from_bytes",
                              tuple_of(py, 1, bytes, NULL, NULL), 1);
    if (!value) LEAVE(fmi2Error);
    SlaveState *st = mem_alloc(in->alloc, sizeof *st);
    if (!st) {
        py->DecRef(value);
        LOG_ERROR(in, "fmi2DeSerializeFMUstate: out of memory");
        LEAVE(fmi2Error);
    }
    st->magic = STATE_MAGIC;
    st->value = value;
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
    LEAVE(st);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *in = checked(c, "fmi2CancelStep");
    if (in) LOG_ERROR(in, "fmi2CancelStep: doStep never returns fmi2Pending here");
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component c, const char *fmi)
{
    Instance *in = checked(c, fmi);
    if (!in) return fmi2Error;
    report(in->logger, in->env, in->name, fmi2Discard, "logStatusDiscard", 0,
           "%s: this status is not available (doStep is synchronous)", fmi);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s, (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *in = checked(c, "fmi2GetRealStatus");
    if (in && s == fmi2LastSuccessfulTime && value) {
        *value = in->last_time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s, (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *in = checked(c, "fmi2GetBooleanStatus");
    if (in && s == fmi2Terminated && value) {
        *value = fmi2False; /* the slave never asks to terminate */
        return fmi2OK;
    }
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s, (void)value;
    return no_status(c, "fmi2GetStringStatus");
}
