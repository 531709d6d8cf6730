/* fmi2_python_slave.h - what the two halves of the export library for Python slaves share.
 *
 * The export library (compiled per FMU by fmu_export/python_export_library.py) is two files:
 *   fmi2_python_slave_python.c  interpreter embedding: finding and starting CPython through a
 *                               dlsym'd C API table, importing and constructing the slave,
 *                               calling its methods under the GIL, exceptions -> messages,
 *                               forwarding the slave's log queue;
 *   fmi2_python_slave.c         the FMI 2.0 glue: the fmi2* functions, the life-cycle state
 *                               machine, argument checks, logging, the FMU states.
 * The instance and the C API table are defined here. No global mutable state: everything lives
 * in the instance, allocated through the host's allocateMemory when it gives one.
 */
#ifndef FMI2_PYTHON_SLAVE_H
#define FMI2_PYTHON_SLAVE_H

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include "fmi2Functions.h"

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
#define N_HOT_METHODS 4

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

/* The FMI 2.0 co-simulation life cycle, as the native FMUs' instance core (fmu_instance.c)
 * enforces it: the glue refuses a call out of order with fmi2Error before the slave sees it. */
typedef enum {
    PHASE_INSTANTIATED,
    PHASE_INITIALIZATION,
    PHASE_STEP_COMPLETE,
    PHASE_TERMINATED,
    PHASE_ERROR /* exitInitializationMode failed: only fmi2Reset and fmi2FreeInstance */
} Phase;

typedef struct SlaveState SlaveState;

/* An FMU state: what the slave's _get_fmu_state returned, on the instance's list of states
 * (so fmi2FreeInstance frees those the host did not). */
struct SlaveState {
    uint32_t magic;
    PyObj *value;
    SlaveState *next;
    SlaveState *prev;
};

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
    PyObj *hot[N_HOT_METHODS]; /* bound methods of HOT_METHODS, looked up once per slave */
    fmi2Real last_time;    /* end of the last successful doStep */
    Phase phase;           /* the life-cycle state (the glue's state machine) */
    int discarded;         /* a doStep returned fmi2Discard (for slaves without `failed`) */
    SlaveState *states;    /* the FMU states made by this instance and not freed yet */
} Instance;

static inline void *mem_alloc(fmi2CallbackAllocateMemory alloc, size_t n)
{
    return alloc ? alloc(n, 1) : calloc(n, 1);
}

static inline void mem_free(fmi2CallbackFreeMemory release, void *p)
{
    if (!p) return;
    if (release)
        release(p);
    else
        free(p);
}

/* ---- fmi2_python_slave.c: logging */

/* A message on the host's logger and, when to_stderr (or when there is no logger), on stderr.
 * The logger gets the finished text with every '%' doubled. */
void report(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
            fmi2Status status, const char *category, int to_stderr, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 7, 8)))
#endif
    ;

#define LOG_ERROR(in, ...)                                                                     \
    report((in)->logger, (in)->env, (in)->name, fmi2Error, "logStatusError", 1, __VA_ARGS__)

/* ---- fmi2_python_slave_python.c: the interpreter and the slave (GIL held where noted) */

/* Find CPython (the host's, else libpython loaded here) and start it when nobody has; fills
 * in->py and in->interpreter. 0 on success, else a full explanation in err. */
int find_interpreter(Instance *in, char *err, size_t n);
/* The interpreter is initialised and not finalising (callable without the GIL). */
int interpreter_alive(const Instance *in);
/* Import the slave module named by <resources>/slavemodule.txt, construct the slave, check
 * the GUID against its class's fmu_guid. 0 on success (after reporting otherwise). GIL held. */
int create_slave(Instance *in, fmi2Boolean visible, const char *guid);
/* A fresh slave object from the saved class and keyword arguments, or NULL after reporting
 * (for fmi2Reset). GIL held. */
PyObj *new_slave(Instance *in, const char *fmi);
/* Drop every Python reference of the instance (takes the GIL itself; nothing when the
 * interpreter is gone). */
void release_python(Instance *in);
/* slave.<method>(*args): a new reference, or NULL after reporting. args is stolen (NULL with
 * nargs > 0 means building the arguments failed). GIL held. */
PyObj *call_slave(Instance *in, const char *fmi, const char *method, PyObj *args, int nargs);
/* A tuple of n (<= 3) stolen new references (a NULL item makes the tuple NULL). GIL held. */
PyObj *tuple_of(const PyApi *py, int n, PyObj *a, PyObj *b, PyObj *c);
/* The pending exception as one line (and its traceback into tb when given); clears it. */
void take_exception(const PyApi *py, char *line, size_t n, char *tb, size_t tbn, int *expected);
/* Log the pending exception of a failed call; GIL held. */
void report_exception(Instance *in, const char *what);
/* Forward and empty the slave's log queue; GIL held. */
void drain_log(Instance *in);
/* Forget the cached bound methods (the slave object changes or goes). GIL held. */
void drop_hot_methods(Instance *in);
/* The truth of the slave's attribute `name` (1 or 0; None is 0), or -1 when it has none.
 * GIL held; leaves no exception pending. */
int slave_flag(Instance *in, const char *name);
/* The slave's attribute `name` as a C string copied into out (empty when it has none). */
void slave_text(Instance *in, const char *name, char *out, size_t n);

#endif
