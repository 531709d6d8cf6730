/* fmi2_python_slave_python.c - the export library's interpreter embedding (see
 * fmi2_python_slave.h for how the library is split): finding and starting CPython, the GIL,
 * importing and constructing the slave, calling its methods, exceptions -> messages.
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
 * Every Python exception is caught here: call_slave returns NULL after report_exception has
 * put a message on the host's logger and on stderr naming the call and the exception, with the
 * traceback on stderr, except for an exception whose class has a true attribute
 * fmi_call_error (the adapter's FmiCallError: a call the slave refuses as FMI prescribes),
 * reported as its message in one line. The FMI glue turns that NULL into a status.
 */
#define _GNU_SOURCE /* RTLD_DEFAULT */
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "fmi2_python_slave.h"

#if defined(__GLIBC__) && defined(__x86_64__)
/* glibc 2.34 moved dlopen/dlsym/dlerror into libc under new symbol versions; bind to the
 * original x86_64 versions, which every glibc has (in libdl before 2.34, which any host that
 * dlopens an FMU has loaded), so a build on a new system does not demand glibc >= 2.34.
 * Tested here on glibc 2.36 only. */
__asm__(".symver dlopen,dlopen@GLIBC_2.2.5");
__asm__(".symver dlsym,dlsym@GLIBC_2.2.5");
__asm__(".symver dlerror,dlerror@GLIBC_2.2.5");
#endif

/* ------------------------------------------------------------------ the CPython C API table */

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

/* The methods called at every communication step: their bound methods are cached. */
static const char *const HOT_METHODS[N_HOT_METHODS] = {"do_step", "get_real", "set_real",
                                                       "_get_log_queue"};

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
int find_interpreter(Instance *in, char *err, size_t n)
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
void take_exception(const PyApi *py, char *line, size_t n, char *tb, size_t tbn,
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
void report_exception(Instance *in, const char *what)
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

void drain_log(Instance *in)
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
PyObj *tuple_of(const PyApi *py, int n, PyObj *a, PyObj *b, PyObj *c)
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
PyObj *call_slave(Instance *in, const char *fmi, const char *method, PyObj *args,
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
    for (int i = 0; i < N_HOT_METHODS; i++) {
        if (strcmp(method, HOT_METHODS[i]) != 0) continue;
        if (!in->hot[i]) in->hot[i] = in->py.GetAttrString(in->slave, method);
        if (in->hot[i]) in->py.IncRef(in->hot[i]);
        return in->hot[i];
    }
    return in->py.GetAttrString(in->slave, method);
}

/* Forget the cached bound methods (the slave object changes or goes). GIL held. */
void drop_hot_methods(Instance *in)
{
    for (int i = 0; i < N_HOT_METHODS; i++) {
        in->py.DecRef(in->hot[i]);
        in->hot[i] = NULL;
    }
}

int interpreter_alive(const Instance *in)
{
    return in->py.IsInitialized() && !(in->py.IsFinalizing && in->py.IsFinalizing());
}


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
int create_slave(Instance *in, fmi2Boolean visible, const char *guid)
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

void release_python(Instance *in)
{
    if (!in->py.DecRef || !interpreter_alive(in)) return; /* never touch a dead interpreter */
    int g = in->py.GILEnsure();
    drop_hot_methods(in);
    in->py.DecRef(in->strings);
    in->py.DecRef(in->slave);
    in->py.DecRef(in->kwargs);
    in->py.DecRef(in->cls);
    in->strings = in->slave = in->kwargs = in->cls = NULL;
    for (SlaveState *st = in->states; st; st = st->next) { /* the host's unfreed states */
        in->py.DecRef(st->value);
        st->value = NULL;
    }
    in->py.GILRelease(g);
}

PyObj *new_slave(Instance *in, const char *fmi)
{
    const PyApi *py = &in->py;
    PyObj *empty = py->TupleNew(0);
    PyObj *fresh = empty ? py->Call(in->cls, empty, in->kwargs) : NULL;
    py->DecRef(empty);
    if (!fresh) {
        char what[160];
        snprintf(what, sizeof what, "%s (constructing %s)", fmi, PYSLAVE_CLASS);
        report_exception(in, what);
    }
    return fresh;
}

int slave_flag(Instance *in, const char *name)
{
    const PyApi *py = &in->py;
    PyObj *o = in->slave ? py->GetAttrString(in->slave, name) : NULL;
    int t = o ? py->IsTrue(o) : -1;
    py->DecRef(o);
    py->ErrClear();
    return t < 0 ? -1 : t;
}

void slave_text(Instance *in, const char *name, char *out, size_t n)
{
    const PyApi *py = &in->py;
    PyObj *o = in->slave ? py->GetAttrString(in->slave, name) : NULL;
    PyObj *s = o && o != py->None ? py->Str(o) : NULL;
    const char *t = s ? py->UnicodeAsUTF8(s) : NULL;
    snprintf(out, n, "%s", t ? t : "");
    py->DecRef(s);
    py->DecRef(o);
    py->ErrClear();
}
