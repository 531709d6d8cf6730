/*
 * loop_host.c - a plain C co-simulation host (FMI 2.0 or FMI 3.0 Co-Simulation) that runs a
 * system of FMUs the way this project's master (cosim) does, with no Python anywhere.
 *
 * It loads each FMU's shared library itself (dlopen on POSIX, LoadLibrary on Windows), steps
 * the components Gauss-Seidel in the order given (for the paper loop: Controller, Arm,
 * Reference), and writes the recorded outputs as CSV and/or a checksum. Like cosim's master:
 *   instantiate all; per component: setupExperiment (FMI 2), parameters, enter initialization;
 *   initial exchange (read every output, then per component set its inputs from its sources
 *   and re-read its outputs); exit initialization for all; read all; record row 0 (t0);
 *   per period k (t_k = t0 + k h, from the integer k): per component in order set its inputs
 *   from the current values of their sources, doStep(t_k, h), read its outputs; record row k+1.
 *
 * The system comes from a plan file (written by tests/_native_support.py from an SSP and the
 * FMUs' model descriptions), one directive per line, '#' starts a comment:
 *   fmi 2|3
 *   step H            communication step (s)
 *   steps N           number of periods
 *   start T0          start time (default 0)
 *   unit NAME TOKEN RESOURCE LIBRARY...
 *                     TOKEN: guid / instantiation token; RESOURCE: the resource location
 *                     (FMI 2: file:// URI, FMI 3: a path ending in a separator; "-" = none);
 *                     LIBRARY: the rest of the line (may contain spaces)
 *   set UNIT TYPE VR VALUE...   a start/parameter value before initialization;
 *                     TYPE R (Real/Float64), I (Integer/Int32), B (Boolean 0/1), S (String:
 *                     the rest of the line)
 *   conn SRC_UNIT SRC_VR DST_UNIT DST_VR     a Real connection (0-based unit indices)
 *   rec UNIT VR NAME  record a Real output (CSV column NAME)
 *   csv PATH...       write the recorded rows (time first) to PATH (default: no CSV)
 *
 * Output on stdout: "STEPS k" (periods done), "FINAL name value" per recorded variable
 * (%.17g), "CHECKSUM x" (FNV-1a 64 over the bytes of every recorded double, rows 0..k) and
 * "WALL_S x" / "CPU_S x" (wall-clock / processor time of the stepping loop; on Windows clock()
 * is wall-clock time too). Messages of the FMUs' loggers go to stderr.
 * Exit 0 when every call returned OK (FMI 2: also fmi2Warning), 2 when a doStep returned
 * Discard, 1 otherwise (bad plan, missing library/symbol, failed call). Every instance and
 * library is freed and main returns normally in every case after the plan was read.
 *
 * Build (Linux): gcc -std=c99 -O2 -Wall -Wextra -I<fmpy>/c-code loop_host.c -ldl -o loop_host
 * Build (win64): x86_64-w64-mingw32-gcc -std=c99 -O2 -Wall -Wextra -I<fmpy>/c-code loop_host.c \
 *                -o loop_host.exe
 */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200809L
#endif
#include <errno.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#if defined(_WIN32)
#include <windows.h>
typedef HMODULE LibHandle;
static LibHandle lib_open(const char *path) { return LoadLibraryA(path); }
static void *lib_sym(LibHandle h, const char *name)
{
    return (void *)(uintptr_t)GetProcAddress(h, name);
}
static void lib_close(LibHandle h) { FreeLibrary(h); }
static const char *lib_error(void) { return "LoadLibrary failed"; }
static double now_s(void)
{
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
#else
#include <dlfcn.h>
#include <time.h>
typedef void *LibHandle;
static LibHandle lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(LibHandle h, const char *name) { return dlsym(h, name); }
static void lib_close(LibHandle h) { dlclose(h); }
static const char *lib_error(void)
{
    const char *e = dlerror();
    return e ? e : "dlopen failed";
}
static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#endif

#define MAX_UNITS 16
#define MAX_LINE 8192

/* ------------------------------------------------------------------ plan */

typedef struct {
    int unit;
    char type; /* R I B S */
    unsigned int vr;
    double real;
    int integer;
    char *string;
} Setting;

typedef struct {
    int src, dst;
    unsigned int src_vr, dst_vr;
} Conn;

typedef struct {
    int unit;
    unsigned int vr;
    char *name;
} Rec;

typedef struct {
    int fmi;
    double h, t0;
    long steps;
    int n_units;
    char *name[MAX_UNITS], *token[MAX_UNITS], *resource[MAX_UNITS], *library[MAX_UNITS];
    Setting *sets;
    size_t n_sets;
    Conn *conns;
    size_t n_conns;
    Rec *recs;
    size_t n_recs;
    char *csv;
} Plan;

static char *dup_str(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

static void plan_free(Plan *p)
{
    for (int i = 0; i < p->n_units; i++) {
        free(p->name[i]);
        free(p->token[i]);
        free(p->resource[i]);
        free(p->library[i]);
    }
    for (size_t i = 0; i < p->n_sets; i++) free(p->sets[i].string);
    for (size_t i = 0; i < p->n_recs; i++) free(p->recs[i].name);
    free(p->sets);
    free(p->conns);
    free(p->recs);
    free(p->csv);
}

/* Grow *arr (elements of size sz) to hold n + 1 elements. */
static int grow(void **arr, size_t n, size_t sz)
{
    void *q = realloc(*arr, (n + 1) * sz);
    if (!q) return 0;
    *arr = q;
    return 1;
}

static char *skip_ws(char *s)
{
    while (*s == ' ' || *s == '\t') s++;
    return s;
}

/* Next whitespace-delimited token of *s (NUL-terminated in place), or NULL. */
static char *token(char **s)
{
    char *a = skip_ws(*s);
    if (!*a) return NULL;
    char *b = a;
    while (*b && *b != ' ' && *b != '\t') b++;
    if (*b) *b++ = '\0';
    *s = b;
    return a;
}

/* The rest of the line (leading blanks skipped), or NULL when empty. */
static char *rest(char **s)
{
    char *a = skip_ws(*s);
    return *a ? a : NULL;
}

static int parse_long(const char *s, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi) return 0;
    *out = v;
    return 1;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno == ERANGE || end == s || *end) return 0;
    *out = v;
    return 1;
}

static int parse_unit(const Plan *p, const char *s, int *out)
{
    long v;
    if (!s || !parse_long(s, 0, p->n_units - 1, &v)) return 0;
    *out = (int)v;
    return 1;
}

static int parse_vr(const char *s, unsigned int *out)
{
    long v;
    if (!s || !parse_long(s, 0, 0x7fffffffL, &v)) return 0;
    *out = (unsigned int)v;
    return 1;
}

#define PLAN_ERR(...)                                                                    \
    do {                                                                                 \
        fprintf(stderr, "plan %s line %ld: ", path, lineno);                            \
        fprintf(stderr, __VA_ARGS__);                                                    \
        fprintf(stderr, "\n");                                                           \
        ok = 0;                                                                          \
        goto done;                                                                       \
    } while (0)

static int plan_read(const char *path, Plan *p)
{
    memset(p, 0, sizeof *p);
    p->fmi = 2;
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "cannot open plan %s\n", path);
        return 0;
    }
    char line[MAX_LINE];
    long lineno = 0;
    int ok = 1;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        size_t len = strlen(line);
        if (len == sizeof line - 1 && line[len - 1] != '\n') PLAN_ERR("line too long");
        while (len && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = '\0';
        char *s = line;
        char *kw = token(&s);
        if (!kw || kw[0] == '#') continue;
        if (!strcmp(kw, "fmi")) {
            long v;
            char *a = token(&s);
            if (!a || !parse_long(a, 2, 3, &v)) PLAN_ERR("fmi: expected 2 or 3");
            p->fmi = (int)v;
        } else if (!strcmp(kw, "step")) {
            char *a = token(&s);
            if (!a || !parse_double(a, &p->h) || !(p->h > 0.0) || p->h > 1e6)
                PLAN_ERR("step: expected a number in (0, 1e6]");
        } else if (!strcmp(kw, "start")) {
            char *a = token(&s);
            if (!a || !parse_double(a, &p->t0) || !(p->t0 > -1e9 && p->t0 < 1e9))
                PLAN_ERR("start: expected a number in (-1e9, 1e9)");
        } else if (!strcmp(kw, "steps")) {
            char *a = token(&s);
            if (!a || !parse_long(a, 1, 100000000L, &p->steps))
                PLAN_ERR("steps: expected an integer in [1, 1e8]");
        } else if (!strcmp(kw, "unit")) {
            if (p->n_units >= MAX_UNITS) PLAN_ERR("more than %d units", MAX_UNITS);
            char *name = token(&s), *tok = token(&s), *res = token(&s), *lib = rest(&s);
            if (!lib) PLAN_ERR("unit: expected NAME TOKEN RESOURCE LIBRARY");
            int i = p->n_units;
            p->name[i] = dup_str(name);
            p->token[i] = dup_str(tok);
            p->resource[i] = dup_str(strcmp(res, "-") ? res : "");
            p->library[i] = dup_str(lib);
            p->n_units++;
            if (!p->name[i] || !p->token[i] || !p->resource[i] || !p->library[i])
                PLAN_ERR("out of memory");
        } else if (!strcmp(kw, "set")) {
            Setting st;
            memset(&st, 0, sizeof st);
            char *u = token(&s), *t = token(&s), *vr = token(&s);
            if (!parse_unit(p, u, &st.unit)) PLAN_ERR("set: bad unit index");
            if (!t || strlen(t) != 1 || !strchr("RIBS", t[0])) PLAN_ERR("set: type R|I|B|S");
            if (!parse_vr(vr, &st.vr)) PLAN_ERR("set: bad value reference");
            st.type = t[0];
            if (st.type == 'S') {
                char *v = rest(&s);
                st.string = dup_str(v ? v : "");
                if (!st.string) PLAN_ERR("out of memory");
            } else {
                char *v = token(&s);
                long iv;
                if (!v) PLAN_ERR("set: missing value");
                if (st.type == 'R' && !parse_double(v, &st.real)) PLAN_ERR("set: bad Real");
                if (st.type == 'I') {
                    if (!parse_long(v, -2147483647L - 1, 2147483647L, &iv))
                        PLAN_ERR("set: bad Integer");
                    st.integer = (int)iv;
                }
                if (st.type == 'B') {
                    if (!parse_long(v, 0, 1, &iv)) PLAN_ERR("set: Boolean must be 0 or 1");
                    st.integer = (int)iv;
                }
            }
            if (!grow((void **)&p->sets, p->n_sets, sizeof st)) {
                free(st.string);
                PLAN_ERR("out of memory");
            }
            p->sets[p->n_sets++] = st;
        } else if (!strcmp(kw, "conn")) {
            Conn c;
            char *a = token(&s), *b = token(&s), *d = token(&s), *e = token(&s);
            if (!parse_unit(p, a, &c.src) || !parse_vr(b, &c.src_vr) ||
                !parse_unit(p, d, &c.dst) || !parse_vr(e, &c.dst_vr))
                PLAN_ERR("conn: expected SRC_UNIT SRC_VR DST_UNIT DST_VR");
            if (!grow((void **)&p->conns, p->n_conns, sizeof c)) PLAN_ERR("out of memory");
            p->conns[p->n_conns++] = c;
        } else if (!strcmp(kw, "rec")) {
            Rec r;
            char *u = token(&s), *vr = token(&s), *name = token(&s);
            if (!parse_unit(p, u, &r.unit) || !parse_vr(vr, &r.vr) || !name)
                PLAN_ERR("rec: expected UNIT VR NAME");
            r.name = dup_str(name);
            if (!r.name) PLAN_ERR("out of memory");
            if (!grow((void **)&p->recs, p->n_recs, sizeof r)) {
                free(r.name);
                PLAN_ERR("out of memory");
            }
            p->recs[p->n_recs++] = r;
        } else if (!strcmp(kw, "csv")) {
            char *a = rest(&s);
            if (!a) PLAN_ERR("csv: expected a path");
            free(p->csv);
            p->csv = dup_str(a);
            if (!p->csv) PLAN_ERR("out of memory");
        } else {
            PLAN_ERR("unknown directive '%s'", kw);
        }
    }
    if (ok && p->n_units == 0) {
        fprintf(stderr, "plan %s: no unit\n", path);
        ok = 0;
    }
    if (ok && (p->h <= 0.0 || p->steps <= 0)) {
        fprintf(stderr, "plan %s: step and steps are required\n", path);
        ok = 0;
    }
done:
    fclose(f);
    return ok;
}

/* ------------------------------------------------------------------ FMI binding */

typedef struct {
    /* FMI 2.0 */
    fmi2InstantiateTYPE *instantiate2;
    fmi2SetupExperimentTYPE *setup2;
    fmi2EnterInitializationModeTYPE *enter2;
    fmi2ExitInitializationModeTYPE *exit2;
    fmi2SetRealTYPE *set_real2;
    fmi2SetIntegerTYPE *set_int2;
    fmi2SetBooleanTYPE *set_bool2;
    fmi2SetStringTYPE *set_string2;
    fmi2GetRealTYPE *get_real2;
    fmi2DoStepTYPE *step2;
    fmi2TerminateTYPE *terminate2;
    fmi2FreeInstanceTYPE *free2;
    /* FMI 3.0 */
    fmi3InstantiateCoSimulationTYPE *instantiate3;
    fmi3EnterInitializationModeTYPE *enter3;
    fmi3ExitInitializationModeTYPE *exit3;
    fmi3SetFloat64TYPE *set_f64_3;
    fmi3SetInt32TYPE *set_i32_3;
    fmi3SetBooleanTYPE *set_bool3;
    fmi3SetStringTYPE *set_string3;
    fmi3GetFloat64TYPE *get_f64_3;
    fmi3DoStepTYPE *step3;
    fmi3TerminateTYPE *terminate3;
    fmi3FreeInstanceTYPE *free3;
} Api;

typedef struct {
    const char *name;
    LibHandle lib;
    Api api;
    void *inst; /* fmi2Component or fmi3Instance */
    int initialized;
    /* inputs of this unit: connections with dst == this unit */
    unsigned int *in_vr;
    size_t *in_src; /* index into the value table of the source outputs */
    double *in_val;
    size_t n_in;
    /* outputs read after each step (connected or recorded) */
    unsigned int *out_vr;
    double *out_val; /* points into the shared value table */
    size_t n_out;
} Unit;

static int load_sym(LibHandle lib, const char *uname, const char *sym, void **out)
{
    *out = lib_sym(lib, sym);
    if (!*out) {
        fprintf(stderr, "unit %s: missing symbol %s\n", uname, sym);
        return 0;
    }
    return 1;
}

#define SYM(field, sym) ok &= load_sym(u->lib, u->name, sym, (void **)&u->api.field)

static int bind_unit(Unit *u, int fmi)
{
    int ok = 1;
    if (fmi == 2) {
        SYM(instantiate2, "fmi2Instantiate");
        SYM(setup2, "fmi2SetupExperiment");
        SYM(enter2, "fmi2EnterInitializationMode");
        SYM(exit2, "fmi2ExitInitializationMode");
        SYM(set_real2, "fmi2SetReal");
        SYM(set_int2, "fmi2SetInteger");
        SYM(set_bool2, "fmi2SetBoolean");
        SYM(set_string2, "fmi2SetString");
        SYM(get_real2, "fmi2GetReal");
        SYM(step2, "fmi2DoStep");
        SYM(terminate2, "fmi2Terminate");
        SYM(free2, "fmi2FreeInstance");
    } else {
        SYM(instantiate3, "fmi3InstantiateCoSimulation");
        SYM(enter3, "fmi3EnterInitializationMode");
        SYM(exit3, "fmi3ExitInitializationMode");
        SYM(set_f64_3, "fmi3SetFloat64");
        SYM(set_i32_3, "fmi3SetInt32");
        SYM(set_bool3, "fmi3SetBoolean");
        SYM(set_string3, "fmi3SetString");
        SYM(get_f64_3, "fmi3GetFloat64");
        SYM(step3, "fmi3DoStep");
        SYM(terminate3, "fmi3Terminate");
        SYM(free3, "fmi3FreeInstance");
    }
    return ok;
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "LOG [%s] status=%d %s: ", name ? name : "?", (int)status,
            category ? category : "");
    vfprintf(stderr, message ? message : "", args);
    fprintf(stderr, "\n");
    va_end(args);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message)
{
    fprintf(stderr, "LOG [%s] status=%d %s: %s\n", env ? (const char *)env : "?", (int)status,
            category ? category : "", message ? message : "");
}

static void *alloc2(size_t n, size_t size) { return calloc(n, size); }

static const fmi2CallbackFunctions CALLBACKS2 = {logger2, alloc2, free, NULL, NULL};

/* Status of one call: 0 OK/Warning, otherwise the FMI status value (2 Discard, ...). */
static int bad(int status) { return status > 1 ? status : 0; }

static int set_one(Unit *u, int fmi, const Setting *s)
{
    unsigned int vr = s->vr;
    if (fmi == 2) {
        fmi2Boolean b = s->integer ? fmi2True : fmi2False;
        fmi2String str = s->string;
        switch (s->type) {
        case 'R': return bad(u->api.set_real2(u->inst, &vr, 1, &s->real));
        case 'I': return bad(u->api.set_int2(u->inst, &vr, 1, &s->integer));
        case 'B': return bad(u->api.set_bool2(u->inst, &vr, 1, &b));
        default: return bad(u->api.set_string2(u->inst, &vr, 1, &str));
        }
    }
    fmi3Int32 i32 = s->integer;
    fmi3Boolean b3 = s->integer != 0;
    fmi3String str3 = s->string;
    switch (s->type) {
    case 'R': return bad(u->api.set_f64_3(u->inst, &vr, 1, &s->real, 1));
    case 'I': return bad(u->api.set_i32_3(u->inst, &vr, 1, &i32, 1));
    case 'B': return bad(u->api.set_bool3(u->inst, &vr, 1, &b3, 1));
    default: return bad(u->api.set_string3(u->inst, &vr, 1, &str3, 1));
    }
}

static int read_outputs(Unit *u, int fmi)
{
    if (!u->n_out) return 0;
    if (fmi == 2) return bad(u->api.get_real2(u->inst, u->out_vr, u->n_out, u->out_val));
    return bad(u->api.get_f64_3(u->inst, u->out_vr, u->n_out, u->out_val, u->n_out));
}

static int set_inputs(Unit *u, int fmi, const double *table)
{
    if (!u->n_in) return 0;
    for (size_t j = 0; j < u->n_in; j++) u->in_val[j] = table[u->in_src[j]];
    if (fmi == 2) return bad(u->api.set_real2(u->inst, u->in_vr, u->n_in, u->in_val));
    return bad(u->api.set_f64_3(u->inst, u->in_vr, u->n_in, u->in_val, u->n_in));
}

static int do_step(Unit *u, int fmi, double t, double h)
{
    if (fmi == 2) return bad(u->api.step2(u->inst, t, h, fmi2True));
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    int st = bad(u->api.step3(u->inst, t, h, fmi3True, &event, &terminate, &early, &last));
    if (!st && terminate) {
        fprintf(stderr, "unit %s: doStep asked to terminate at t=%.17g\n", u->name, t);
        st = 3;
    }
    return st;
}

/* ------------------------------------------------------------------ run */

static uint64_t fnv1a(uint64_t hsh, const double *v, size_t n)
{
    const unsigned char *b = (const unsigned char *)v;
    for (size_t i = 0; i < n * sizeof(double); i++) {
        hsh ^= b[i];
        hsh *= 1099511628211ULL;
    }
    return hsh;
}

/* Index of (unit, vr) among the outputs read from unit u, or -1. */
static long out_index(const Unit *u, unsigned int vr)
{
    for (size_t j = 0; j < u->n_out; j++)
        if (u->out_vr[j] == vr) return (long)j;
    return -1;
}

static int add_output(Unit *u, unsigned int vr)
{
    if (out_index(u, vr) >= 0) return 1;
    if (!grow((void **)&u->out_vr, u->n_out, sizeof *u->out_vr)) return 0;
    u->out_vr[u->n_out++] = vr;
    return 1;
}

static int run(const Plan *p)
{
    Unit units[MAX_UNITS];
    memset(units, 0, sizeof units);
    double *table = NULL;  /* every unit's outputs, unit by unit */
    size_t *base = NULL;   /* offset of each unit's outputs in table */
    size_t *rec_pos = NULL;
    double *row = NULL;
    FILE *csv = NULL;
    int rc = 1, st = 0;
    long k = 0;
    uint64_t checksum = 1469598103934665603ULL;
    double wall = 0.0;
    const int fmi = p->fmi;
    size_t n_table = 0;

    /* outputs to read per unit: connection sources and recorded variables */
    for (int i = 0; i < p->n_units; i++) units[i].name = p->name[i];
    for (size_t c = 0; c < p->n_conns; c++)
        if (!add_output(&units[p->conns[c].src], p->conns[c].src_vr)) goto oom;
    for (size_t r = 0; r < p->n_recs; r++)
        if (!add_output(&units[p->recs[r].unit], p->recs[r].vr)) goto oom;
    base = (size_t *)calloc((size_t)p->n_units + 1, sizeof *base);
    if (!base) goto oom;
    for (int i = 0; i < p->n_units; i++) {
        base[i] = n_table;
        n_table += units[i].n_out;
    }
    table = (double *)calloc(n_table + 1, sizeof *table);
    rec_pos = (size_t *)calloc(p->n_recs + 1, sizeof *rec_pos);
    row = (double *)calloc(p->n_recs + 2, sizeof *row);
    if (!table || !rec_pos || !row) goto oom;
    for (int i = 0; i < p->n_units; i++) units[i].out_val = table + base[i];
    for (size_t r = 0; r < p->n_recs; r++)
        rec_pos[r] = base[p->recs[r].unit] +
                     (size_t)out_index(&units[p->recs[r].unit], p->recs[r].vr);
    for (size_t c = 0; c < p->n_conns; c++) {
        const Conn *cn = &p->conns[c];
        Unit *d = &units[cn->dst];
        if (!grow((void **)&d->in_vr, d->n_in, sizeof *d->in_vr) ||
            !grow((void **)&d->in_src, d->n_in, sizeof *d->in_src) ||
            !grow((void **)&d->in_val, d->n_in, sizeof *d->in_val))
            goto oom;
        d->in_vr[d->n_in] = cn->dst_vr;
        d->in_src[d->n_in] = base[cn->src] + (size_t)out_index(&units[cn->src], cn->src_vr);
        d->n_in++;
    }

    /* load and instantiate */
    for (int i = 0; i < p->n_units; i++) {
        Unit *u = &units[i];
        u->lib = lib_open(p->library[i]);
        if (!u->lib) {
            fprintf(stderr, "unit %s: cannot load %s: %s\n", u->name, p->library[i], lib_error());
            goto cleanup;
        }
        if (!bind_unit(u, fmi)) goto cleanup;
        if (fmi == 2)
            u->inst = u->api.instantiate2(u->name, fmi2CoSimulation, p->token[i],
                                          p->resource[i], &CALLBACKS2, fmi2False, fmi2True);
        else
            u->inst = u->api.instantiate3(u->name, p->token[i], p->resource[i], fmi3False,
                                          fmi3True, fmi3False, fmi3False, NULL, 0,
                                          (fmi3InstanceEnvironment)u->name, logger3, NULL);
        if (!u->inst) {
            fprintf(stderr, "unit %s: instantiate returned NULL\n", u->name);
            goto cleanup;
        }
    }
    /* parameters, initialization */
    const double t_stop = p->t0 + (double)p->steps * p->h;
    for (int i = 0; i < p->n_units; i++) {
        Unit *u = &units[i];
        if (fmi == 2 && (st = bad(u->api.setup2(u->inst, fmi2False, 0.0, p->t0, fmi2True,
                                               t_stop)))) {
            fprintf(stderr, "unit %s: setupExperiment returned %d\n", u->name, st);
            goto cleanup;
        }
        for (size_t s = 0; s < p->n_sets; s++) {
            if (p->sets[s].unit != i) continue;
            if ((st = set_one(u, fmi, &p->sets[s]))) {
                fprintf(stderr, "unit %s: setting vr %u returned %d\n", u->name, p->sets[s].vr,
                        st);
                goto cleanup;
            }
        }
        st = fmi == 2 ? bad(u->api.enter2(u->inst))
                      : bad(u->api.enter3(u->inst, fmi3False, 0.0, p->t0, fmi3True, t_stop));
        if (st) {
            fprintf(stderr, "unit %s: enterInitializationMode returned %d\n", u->name, st);
            goto cleanup;
        }
        u->initialized = 1;
    }
    for (int i = 0; i < p->n_units; i++)
        if ((st = read_outputs(&units[i], fmi))) goto init_failed;
    for (int i = 0; i < p->n_units; i++)
        if ((st = set_inputs(&units[i], fmi, table)) || (st = read_outputs(&units[i], fmi)))
            goto init_failed;
    for (int i = 0; i < p->n_units; i++) {
        Unit *u = &units[i];
        st = fmi == 2 ? bad(u->api.exit2(u->inst)) : bad(u->api.exit3(u->inst));
        if (st) {
            fprintf(stderr, "unit %s: exitInitializationMode returned %d\n", u->name, st);
            goto cleanup;
        }
    }
    for (int i = 0; i < p->n_units; i++)
        if ((st = read_outputs(&units[i], fmi))) goto init_failed;

    if (p->csv) {
        csv = fopen(p->csv, "w");
        if (!csv) {
            fprintf(stderr, "cannot write %s\n", p->csv);
            goto cleanup;
        }
        fprintf(csv, "time");
        for (size_t r = 0; r < p->n_recs; r++) fprintf(csv, ",%s", p->recs[r].name);
        fprintf(csv, "\n");
    }
#define RECORD(t)                                                                        \
    do {                                                                                 \
        for (size_t r_ = 0; r_ < p->n_recs; r_++) row[r_] = table[rec_pos[r_]];          \
        checksum = fnv1a(checksum, row, p->n_recs);                                      \
        if (csv) {                                                                       \
            fprintf(csv, "%.17g", (t));                                                  \
            for (size_t r_ = 0; r_ < p->n_recs; r_++) fprintf(csv, ",%.17g", row[r_]);   \
            fprintf(csv, "\n");                                                          \
        }                                                                                \
    } while (0)
    RECORD(p->t0);

    rc = 0;
    double w0 = now_s();
    clock_t c0 = clock();
    for (k = 0; k < p->steps; k++) {
        const double t = p->t0 + (double)k * p->h;
        for (int i = 0; i < p->n_units && !rc; i++) {
            Unit *u = &units[i];
            if ((st = set_inputs(u, fmi, table))) {
                fprintf(stderr, "unit %s: set inputs returned %d at t=%.17g\n", u->name, st, t);
                rc = 1;
            } else if ((st = do_step(u, fmi, t, p->h))) {
                fprintf(stderr, "unit %s: doStep returned %d at t=%.17g\n", u->name, st, t);
                rc = st == 2 ? 2 : 1;
            } else if ((st = read_outputs(u, fmi))) {
                fprintf(stderr, "unit %s: get outputs returned %d at t=%.17g\n", u->name, st, t);
                rc = 1;
            }
        }
        if (rc) break;
        RECORD(p->t0 + (double)(k + 1) * p->h);
    }
    wall = now_s() - w0;
    double cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
    printf("STEPS %ld\n", k);
    for (size_t r = 0; r < p->n_recs; r++) printf("FINAL %s %.17g\n", p->recs[r].name, row[r]);
    printf("CHECKSUM %016llx\n", (unsigned long long)checksum);
    printf("WALL_S %.9f\n", wall);
    printf("CPU_S %.9f\n", cpu);
    goto cleanup;

init_failed:
    fprintf(stderr, "initialization: setting or reading a variable returned %d\n", st);
    goto cleanup;
oom:
    fprintf(stderr, "out of memory\n");
cleanup:
    if (csv && fclose(csv) != 0) {
        fprintf(stderr, "error writing %s\n", p->csv);
        if (!rc) rc = 1;
    }
    for (int i = 0; i < p->n_units; i++) {
        Unit *u = &units[i];
        if (u->inst) {
            if (fmi == 2) {
                if (u->initialized) u->api.terminate2(u->inst);
                u->api.free2(u->inst);
            } else {
                if (u->initialized) u->api.terminate3(u->inst);
                u->api.free3(u->inst);
            }
        }
        if (u->lib) lib_close(u->lib);
        free(u->in_vr);
        free(u->in_src);
        free(u->in_val);
        free(u->out_vr);
    }
    free(table);
    free(base);
    free(rec_pos);
    free(row);
    fflush(stdout);
    return rc;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s PLAN\n", argc ? argv[0] : "loop_host");
        return 1;
    }
    Plan plan;
    int ok = plan_read(argv[1], &plan);
    int rc = ok ? run(&plan) : 1;
    plan_free(&plan);
    return rc;
}
