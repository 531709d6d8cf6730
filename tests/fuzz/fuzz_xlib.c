/* fuzz_xlib.c - a libFuzzer harness over FMI 2.0 call sequences against the project's export
 * library for Python slaves (fmu_export/c/fmi2_python_slave.c, fmi2_python_slave_python.c),
 * compiled together with the library's sources, so the sanitizers and the coverage counters
 * see every byte of it:
 *   clang -fsanitize=fuzzer,address,undefined -DPYSLAVE_CLASS=... -I<fmpy c-code> \
 *         -I<folder of xlib_model.h> -I fmu_export/c fuzz_xlib.c fmi2_python_slave*.c -ldl -lm
 * xlib_model.h (written by tests/_fuzz_xlib_support.py from a pythonfmu FMU's
 * modelDescription.xml) gives the GUID, the unzipped resources folder and the variable table.
 * The embedded interpreter is started once per process (the library never finalises it);
 * every execution instantiates a new slave.
 *
 * The input: byte 0 chooses the instantiation (the GUID good, another FMU's, NULL or empty;
 * the resource location as file:///, file:/, file://localhost/, a plain path, a path with a
 * trailing slash, a missing folder, http:, NULL; co-simulation or model exchange; logging),
 * then every byte is an operation (setup/enter/exit initialization, set/get Real, Integer,
 * Boolean, String with value references in and out of range, doStep with drawn t and h, get,
 * set, free, serialize/deserialize states, forge a serialized state, reset, terminate, status
 * queries, logging, the unsupported functions), followed by the operands it draws.
 *
 * Oracle (abort on violation, so libFuzzer records the input; the reason on stdout):
 *  - fmi2Instantiate answers an instance exactly for the FMU's own GUID, a good resource
 *    location and co-simulation;
 *  - after every OK doStep, fmi2SetFMUstate, fmi2ExitInitializationMode and fmi2GetReal of an
 *    initialized instance that has not failed (fmi2Terminated false), every Real output is
 *    finite, and an OK doStep leaves lastSuccessfulTime finite (before initialization the
 *    parameters and the outputs computed from them are the host's, judged at
 *    exitInitializationMode, as in the native FMUs);
 *  - the library's own serialized state (exact or larger buffer) deserializes and sets with
 *    OK; a buffer one byte short is refused;
 *  - a forged state (a number other than an input's replaced by NaN or +-Infinity in a running
 *    state that has not failed) is refused by fmi2DeSerializeFMUstate or fmi2SetFMUstate; any
 *    other forged state that is accepted leaves finite outputs and a healthy next OK step;
 *  - no doStep takes more than FUZZ_STEP_CPU_S of processor time;
 *  - fmi2FreeInstance gives back every block the library took through allocateMemory (the
 *    states the host did not free included);
 *  - every status is fmi2OK..fmi2Fatal; ASan/UBSan: no memory error, no undefined behaviour.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "xlib_model.h"

#define FUZZ_STEP_CPU_S 5.0
#define FUZZ_MAX_OPS 48
#define FUZZ_URI_LEN 4200

enum { XT_REAL, XT_INTEGER, XT_BOOLEAN, XT_STRING };
enum { XC_INPUT, XC_OUTPUT, XC_PARAMETER, XC_OTHER };

typedef struct {
    const uint8_t *p;
    size_t n;
} Input;

static long live_blocks; /* allocateMemory - freeMemory */

static void *alloc_cb(size_t n, size_t size)
{
    void *p = calloc(n, size);
    if (p) live_blocks++;
    return p;
}

static void free_cb(void *p)
{
    if (p) live_blocks--;
    free(p);
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env, (void)name, (void)status, (void)category, (void)message;
}

static char forged_note[512]; /* the forgery of the current forge(), for the report */

static void fail(const char *what, const char *detail, double value)
{
    printf("FUZZ ORACLE: %s (%s = %.17g)%s\n", what, detail, value, forged_note);
    fflush(stdout);
    abort();
}

static fmi2Status seen(fmi2Status st, const char *fmi)
{
    if ((int)st < fmi2OK || (int)st > fmi2Fatal) fail("status out of range", fmi, (double)st);
    return st;
}

static int take(Input *in, uint8_t *b)
{
    if (in->n == 0) return 0;
    *b = *in->p++;
    in->n--;
    return 1;
}

static uint8_t byte(Input *in)
{
    uint8_t b = 0;
    take(in, &b);
    return b;
}

static double take_real(Input *in)
{
    static const double special[16] = {0.0, 1e-3, -1.0, 0.5, 1e155, -1e155, 1e300, NAN,
                                       -1e300, DBL_MAX, INFINITY, 5e-324, 1e-10, 1e4, 5.0,
                                       -INFINITY};
    uint8_t b = byte(in);
    double x;
    if (b < 0xF0 || in->n < 8) return b < 0xF0 ? special[b & 15] * (1.0 + (b >> 4) / 16.0)
                                               : (double)b;
    memcpy(&x, in->p, 8);
    in->p += 8;
    in->n -= 8;
    return x;
}

/* A value reference: mostly one of the table's (of type `type` when type >= 0), sometimes
 * one out of range. */
static fmi2ValueReference take_vr(Input *in, int type)
{
    uint8_t b = byte(in);
    int i;
    if (b >= 0xF8) return b == 0xFF ? 0xFFFFFFFFu : (fmi2ValueReference)(XLIB_N_VARIABLES + b);
    for (i = 0; i < XLIB_N_VARIABLES; i++) {
        const XlibVariable *v = &XLIB_VARIABLES[(b + i) % XLIB_N_VARIABLES];
        if (type < 0 || v->type == type) return v->vr;
    }
    return XLIB_VARIABLES[b % XLIB_N_VARIABLES].vr;
}

/* ------------------------------------------------------------------ the instance */

typedef struct {
    fmi2Component c;
    fmi2FMUstate s[2];
    int s_init[2]; /* the instance was initialized when the state was taken */
    double t;
    int initialized; /* exitInitializationMode returned OK since the last reset */
    int in_init;     /* in initialization mode */
    int error;       /* exitInitializationMode failed there: until fmi2Reset only reset, free */
} Fuzz;

static const fmi2CallbackFunctions CALLBACKS = {logger, alloc_cb, free_cb, NULL, NULL};

static int has_failed(Fuzz *f)
{
    fmi2Boolean b = fmi2False;
    if (seen(fmi2GetBooleanStatus(f->c, fmi2Terminated, &b), "fmi2GetBooleanStatus") != fmi2OK)
        fail("fmi2GetBooleanStatus(fmi2Terminated) refused", "status", 0);
    return b != fmi2False;
}

static void outputs_finite(Fuzz *f, const char *when)
{
    int i;
    if (!f->initialized || has_failed(f)) return; /* the host's / undefined after a failure */
    for (i = 0; i < XLIB_N_VARIABLES; i++) {
        const XlibVariable *v = &XLIB_VARIABLES[i];
        fmi2Real x = 0.0;
        if (v->type != XT_REAL || v->causality != XC_OUTPUT) continue;
        if (seen(fmi2GetReal(f->c, &v->vr, 1, &x), "fmi2GetReal") != fmi2OK)
            fail(when, v->name, NAN);
        if (!isfinite(x)) fail(when, v->name, x);
    }
}

static fmi2Component instantiate(uint8_t how, int *should)
{
    static const char wrong[] = "{00000000-0000-0000-0000-000000000000}";
    static char uri[FUZZ_URI_LEN];
    const char *guid = XLIB_GUID, *res = uri;
    const unsigned g = how & 7, r = (how >> 3) & 7;
    fmi2Type type = (how & 0x40) ? fmi2ModelExchange : fmi2CoSimulation;
    int good = 1;
    if (g == 5 || g == 6 || g == 7) good = 0;
    if (g == 5) guid = wrong;
    if (g == 6) guid = NULL;
    if (g == 7) guid = "";
    switch (r) {
    case 0: case 1: snprintf(uri, sizeof uri, "file://%s", XLIB_RESOURCES); break;
    case 2: snprintf(uri, sizeof uri, "file:%s", XLIB_RESOURCES); break;
    case 3: snprintf(uri, sizeof uri, "file://localhost%s", XLIB_RESOURCES); break;
    case 4: snprintf(uri, sizeof uri, "%s//", XLIB_RESOURCES); break;
    case 5: snprintf(uri, sizeof uri, "file:///nonexistent/resources"); good = 0; break;
    case 6: snprintf(uri, sizeof uri, "http://localhost%s", XLIB_RESOURCES); good = 0; break;
    default: res = NULL; good = 0; break;
    }
    if (type != fmi2CoSimulation) good = 0;
    *should = good;
    return fmi2Instantiate("fuzz", type, guid, res, &CALLBACKS, (how & 0x80) != 0,
                           (how & 0x80) != 0);
}

static void do_step(Fuzz *f, uint8_t op, Input *in)
{
    double t = f->t, h = 1e-3, last = 0.0;
    clock_t start;
    fmi2Status st;
    if (op & 0x20) h = take_real(in);
    if (op & 0x40) t = take_real(in);
    start = clock();
    st = seen(fmi2DoStep(f->c, t, h, (op & 0x80) != 0), "fmi2DoStep");
    if ((double)(clock() - start) / CLOCKS_PER_SEC > FUZZ_STEP_CPU_S)
        fail("a doStep took longer than the bound", "h", h);
    if (st != fmi2OK) return;
    outputs_finite(f, "an OK doStep left a non-finite output");
    if (seen(fmi2GetRealStatus(f->c, fmi2LastSuccessfulTime, &last), "status") != fmi2OK ||
        !isfinite(last))
        fail("an OK doStep left lastSuccessfulTime not finite", "t + h", last);
    f->t = last;
}

static void set_value(Fuzz *f, int type, Input *in)
{
    static const char *const texts[5] = {"dp5", "rk4", "bogus", "", NULL};
    fmi2ValueReference vr[2];
    size_t n = 1 + (byte(in) & 1), i;
    fmi2Real r[2];
    fmi2Integer k[2];
    fmi2Boolean b[2];
    fmi2String s[2];
    for (i = 0; i < n; i++) {
        vr[i] = take_vr(in, type);
        r[i] = take_real(in);
        k[i] = (fmi2Integer)(int8_t)byte(in);
        b[i] = byte(in) & 1;
        s[i] = texts[byte(in) % 5];
    }
    if (type == XT_REAL) seen(fmi2SetReal(f->c, vr, n, r), "fmi2SetReal");
    else if (type == XT_INTEGER) seen(fmi2SetInteger(f->c, vr, n, k), "fmi2SetInteger");
    else if (type == XT_BOOLEAN) seen(fmi2SetBoolean(f->c, vr, n, b), "fmi2SetBoolean");
    else seen(fmi2SetString(f->c, vr, n, s), "fmi2SetString");
}

static void get_value(Fuzz *f, uint8_t op, Input *in)
{
    const int type = (op >> 5) & 3;
    fmi2ValueReference vr = take_vr(in, (op & 0x80) ? -1 : type);
    fmi2Real r = 0.0;
    fmi2Integer k;
    fmi2Boolean b;
    fmi2String s;
    int i;
    if (type == XT_REAL) {
        if (seen(fmi2GetReal(f->c, &vr, 1, &r), "fmi2GetReal") != fmi2OK || isfinite(r))
            return;
        for (i = 0; i < XLIB_N_VARIABLES; i++)
            if (XLIB_VARIABLES[i].vr == vr && XLIB_VARIABLES[i].causality == XC_OUTPUT &&
                f->initialized && !has_failed(f))
                fail("an OK fmi2GetReal gave a non-finite output", XLIB_VARIABLES[i].name, r);
    } else if (type == XT_INTEGER) {
        seen(fmi2GetInteger(f->c, &vr, 1, &k), "fmi2GetInteger");
    } else if (type == XT_BOOLEAN) {
        seen(fmi2GetBoolean(f->c, &vr, 1, &b), "fmi2GetBoolean");
    } else if (seen(fmi2GetString(f->c, &vr, 1, &s), "fmi2GetString") == fmi2OK && !s) {
        fail("an OK fmi2GetString gave NULL", "vr", vr);
    }
}

/* ------------------------------------------------------------------ FMU states */

/* The serialized bytes of `s` (malloc'd, *n bytes) or NULL. */
static unsigned char *serialize(Fuzz *f, fmi2FMUstate s, size_t *n)
{
    unsigned char *buf;
    if (seen(fmi2SerializedFMUstateSize(f->c, s, n), "size") != fmi2OK) return NULL;
    buf = (unsigned char *)malloc(*n + 1);
    if (!buf) abort();
    if (seen(fmi2SerializeFMUstate(f->c, s, (fmi2Byte *)buf, *n), "serialize") != fmi2OK)
        fail("fmi2SerializeFMUstate refused a buffer of fmi2SerializedFMUstateSize", "n",
             (double)*n);
    buf[*n] = 0;
    return buf;
}

/* Serialize into a short, exact or (how & 2) larger buffer; deserialize and set the bytes;
 * (how & 4) free the copy, else leave it to fmi2FreeInstance. */
static void round_trip(Fuzz *f, fmi2FMUstate s, int initialized, uint8_t how)
{
    size_t n = 0;
    unsigned char *buf = serialize(f, s, &n), *big;
    fmi2FMUstate back = NULL;
    const size_t extra = (how & 2) ? 16 : 0;
    if (!buf) return;
    big = (unsigned char *)malloc(n + 16);
    if (!big) abort();
    if (n > 0 && seen(fmi2SerializeFMUstate(f->c, s, (fmi2Byte *)big, n - 1), "ser") == fmi2OK)
        fail("fmi2SerializeFMUstate accepted a buffer one byte short", "n", (double)n);
    if (seen(fmi2SerializeFMUstate(f->c, s, (fmi2Byte *)big, n + extra), "ser") != fmi2OK)
        fail("fmi2SerializeFMUstate refused a large enough buffer", "size", (double)(n + extra));
    if (seen(fmi2DeSerializeFMUstate(f->c, (fmi2Byte *)big, n + extra, &back), "deser") !=
        fmi2OK)
        fail("the library's own serialized state refused", "size", (double)(n + extra));
    if (seen(fmi2SetFMUstate(f->c, back), "set") == fmi2OK)
        f->initialized = initialized;
    else if (!f->error)
        fail("the library's own deserialized state not set", "size", (double)n);
    outputs_finite(f, "a set round-tripped state has a non-finite output");
    if (how & 4) fmi2FreeFMUstate(f->c, &back); /* else fmi2FreeInstance frees it */
    free(big);
    free(buf);
}

static const char *const REPLACEMENTS[] = {"NaN", "Infinity", "-Infinity", "-NaN", "1e999",
                                           "1e308", "-1e308", "0", "-1", "1e-320", "2.5",
                                           "\"x\"", "null", "true", "[]", "{}", "1e155", "5"};
#define N_NONFINITE 5 /* the first five are not finite numbers (-NaN is not JSON) */
#define N_REPLACEMENTS (sizeof REPLACEMENTS / sizeof REPLACEMENTS[0])

/* 1 when a JSON number (or NaN, Infinity) of the serialized state starts at buf[i]. */
static int number_starts(const unsigned char *buf, size_t i, char prev)
{
    const char ch = (char)buf[i];
    return (prev == ':' || prev == ',' || prev == '[') &&
           (ch == '-' || (ch >= '0' && ch <= '9') || ch == 'N' || ch == 'I');
}

/* Where the (k modulo their number)-th JSON number of buf starts (and its length), or -1. */
static long number_at(const unsigned char *buf, size_t n, unsigned k, size_t *len)
{
    unsigned count = 0, pass;
    size_t i, j;
    for (pass = 0; pass < 2; pass++) {
        char prev = 0;
        unsigned seen_k = 0;
        for (i = 0; i < n; i++) {
            if (number_starts(buf, i, prev) && pass == 1 && seen_k++ == k) {
                for (j = i; j < n && !strchr(",]} ", buf[j]); j++) {}
                *len = j - i;
                return (long)i;
            }
            if (number_starts(buf, i, prev) && pass == 0) count++;
            if (buf[i] != ' ') prev = (char)buf[i];
        }
        if (count == 0) return -1;
        k %= count;
    }
    return -1;
}

/* The serialized state `buf` (NUL-terminated JSON) is one of an initialized instance. */
static int running_state(const unsigned char *buf)
{
    return strstr((const char *)buf, "\"phase\": \"running\"") != NULL ||
           strstr((const char *)buf, "\"phase\": \"terminated\"") != NULL;
}

/* The number at `at` of the serialized state `buf` must be finite: the state is running (or
 * terminated) and has not failed, and the number is not an input's (the host's, judged by the
 * next step; before initialization so are the parameters and the outputs computed from them).
 * The number's key is the nearest "...": before it. */
static int must_be_finite(const unsigned char *buf, size_t at)
{
    size_t end, start;
    int i;
    if (strstr((const char *)buf, "\"failed\": null") == NULL || !running_state(buf)) return 0;
    for (end = at; end >= 2 && !(buf[end - 1] == ' ' && buf[end - 2] == ':'); end--) {}
    if (end < 3 || buf[end - 3] != '"') return 1;
    end -= 3;
    for (start = end; start > 0 && buf[start - 1] != '"'; start--) {}
    for (i = 0; i < XLIB_N_VARIABLES; i++) {
        const XlibVariable *v = &XLIB_VARIABLES[i];
        if (strlen(v->name) == end - start && memcmp(v->name, buf + start, end - start) == 0)
            return v->causality != XC_INPUT;
    }
    return 1;
}

/* Serialize `s`, replace a number by a drawn token (or damage a byte, or truncate), then
 * deserialize and set; the oracle on what is accepted. */
static void forge(Fuzz *f, fmi2FMUstate s, Input *in)
{
    size_t n = 0, len = 0, m;
    unsigned char *buf = serialize(f, s, &n), *out;
    const uint8_t mode = byte(in), k = byte(in), which = byte(in);
    const char *rep = REPLACEMENTS[which % N_REPLACEMENTS];
    int hostile = 0, set_ok;
    fmi2FMUstate g = NULL;
    long at;
    if (!buf) return;
    out = (unsigned char *)malloc(n + 32);
    if (!out) abort();
    at = number_at(buf, n, (unsigned)k | ((unsigned)(mode >> 2) << 8), &len);
    if ((mode & 3) == 0 && n > 0) { /* damage a byte */
        memcpy(out, buf, n);
        out[((size_t)k << 8 | which) % n] ^= (unsigned char)(1 + (mode >> 2));
        m = n;
    } else if ((mode & 3) == 1) { /* truncate */
        m = n ? ((size_t)k << 8 | which) % n : 0;
        memcpy(out, buf, m);
    } else if (at >= 0) { /* replace a number */
        const size_t r = strlen(rep);
        memcpy(out, buf, (size_t)at);
        memcpy(out + at, rep, r);
        memcpy(out + at + r, buf + at + len, n - (size_t)at - len);
        m = n - len + r;
        hostile = (which % N_REPLACEMENTS) < N_NONFINITE && must_be_finite(buf, (size_t)at);
    } else {
        free(out);
        free(buf);
        return;
    }
    if (at >= 0 && (mode & 3) > 1)
        snprintf(forged_note, sizeof forged_note, " after forging %.*s -> %s at byte %ld: ...%.*s",
                 (int)(len < 40 ? len : 40), (const char *)buf + at, rep, at,
                 (int)(at < 80 ? at : 80), (const char *)buf + (at < 80 ? 0 : at - 80));
    else
        snprintf(forged_note, sizeof forged_note, " after forging (mode %d) %.200s", mode & 3,
                 (const char *)buf);
    if (seen(fmi2DeSerializeFMUstate(f->c, (fmi2Byte *)out, m, &g), "deser") == fmi2OK) {
        set_ok = seen(fmi2SetFMUstate(f->c, g), "fmi2SetFMUstate") == fmi2OK;
        if (set_ok && hostile)
            fail("a forged state with a non-finite number was accepted", rep, (double)at);
        if (set_ok) {
            f->initialized = running_state(buf);
            outputs_finite(f, "an accepted forged state has a non-finite output");
            do_step(f, 0, in);
        }
        seen(fmi2FreeFMUstate(f->c, &g), "fmi2FreeFMUstate");
    }
    forged_note[0] = 0;
    free(out);
    free(buf);
}

static void states(Fuzz *f, uint8_t op, Input *in)
{
    static const uint32_t fake[8] = {0x50795354u, 0};
    const int slot = (op >> 7) & 1;
    fmi2FMUstate *s = &f->s[slot];
    switch ((op >> 5) & 3) {
    case 0:
        if (seen(fmi2GetFMUstate(f->c, s), "fmi2GetFMUstate") == fmi2OK)
            f->s_init[slot] = f->initialized;
        break;
    case 1:
        if (*s == NULL) {
            if (seen(fmi2SetFMUstate(f->c, (fmi2FMUstate)fake), "set") == fmi2OK)
                fail("a foreign pointer was set as an FMU state", "state", 0);
        } else if (seen(fmi2SetFMUstate(f->c, *s), "fmi2SetFMUstate") == fmi2OK) {
            f->initialized = f->s_init[slot];
            outputs_finite(f, "a set state has a non-finite output");
        }
        break;
    case 2:
        seen(fmi2FreeFMUstate(f->c, s), "fmi2FreeFMUstate");
        break;
    default:
        if (*s != NULL) {
            const uint8_t how = byte(in);
            if (how & 1) round_trip(f, *s, f->s_init[slot], how);
            else forge(f, *s, in);
        }
        break;
    }
}

/* ------------------------------------------------------------------ the rest */

static void misc_calls(Fuzz *f, uint8_t op)
{
    const char *cats[3] = {"logAll", "logStatusError", (op & 0x20) ? "logBogus" : NULL};
    const fmi2StatusKind kind = (fmi2StatusKind)((op >> 5) & 7);
    fmi2Status st;
    fmi2Real r;
    fmi2Integer n;
    fmi2Boolean b;
    fmi2String s;
    fmi2ValueReference vr = 0;
    fmi2Integer order = 1;
    double x = 0.0;
    seen(fmi2GetStatus(f->c, kind, &st), "fmi2GetStatus");
    seen(fmi2GetRealStatus(f->c, kind, &r), "fmi2GetRealStatus");
    seen(fmi2GetIntegerStatus(f->c, kind, &n), "fmi2GetIntegerStatus");
    seen(fmi2GetBooleanStatus(f->c, kind, &b), "fmi2GetBooleanStatus");
    seen(fmi2GetStringStatus(f->c, kind, &s), "fmi2GetStringStatus");
    seen(fmi2GetStatus(f->c, kind, NULL), "fmi2GetStatus");
    seen(fmi2SetDebugLogging(f->c, (op & 0x80) != 0, (op & 0x40) ? 3 : 0, cats), "logging");
    seen(fmi2CancelStep(f->c), "fmi2CancelStep");
    seen(fmi2SetRealInputDerivatives(f->c, &vr, 1, &order, &x), "derivatives");
    seen(fmi2GetRealOutputDerivatives(f->c, &vr, 1, &order, &x), "derivatives");
    seen(fmi2GetDirectionalDerivative(f->c, &vr, 1, &vr, 1, &x, &x), "directional");
    seen(fmi2GetReal(f->c, &vr, 1, NULL), "fmi2GetReal(NULL)");
    seen(fmi2SetReal(f->c, NULL, 1, &x), "fmi2SetReal(NULL)");
}

static void exit_init(Fuzz *f)
{
    const fmi2Status st = seen(fmi2ExitInitializationMode(f->c), "exit");
    if (st == fmi2OK) {
        f->initialized = 1;
        outputs_finite(f, "an OK exitInitializationMode left a non-finite output");
    }
    if (st == fmi2Error && f->in_init) f->error = 1;
    f->in_init = 0;
}

static void init_calls(Fuzz *f, uint8_t op, Input *in)
{
    const double t0 = (op & 0x20) ? take_real(in) : 0.0;
    f->t = isfinite(t0) ? t0 : 0.0;
    switch ((op >> 6) & 3) {
    case 0: /* the whole initialization */
        if (seen(fmi2SetupExperiment(f->c, fmi2False, 0.0, t0, fmi2False, 0.0), "setup") ||
            seen(fmi2EnterInitializationMode(f->c), "enter"))
            break;
        f->in_init = 1;
        exit_init(f);
        break;
    case 1:
        seen(fmi2SetupExperiment(f->c, (op & 1) != 0, take_real(in), t0, (op & 2) != 0,
                                 take_real(in)), "fmi2SetupExperiment");
        break;
    case 2:
        if (seen(fmi2EnterInitializationMode(f->c), "enter") == fmi2OK) f->in_init = 1;
        break;
    default:
        exit_init(f);
        break;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    Input in = {data, size};
    Fuzz f;
    uint8_t op;
    int ops = 0, should = 0;
    memset(&f, 0, sizeof f);
    if (!take(&in, &op)) return 0;
    f.c = instantiate(op, &should);
    if (should && !f.c) fail("fmi2Instantiate refused a good instantiation", "how", op);
    if (!should && f.c) fail("fmi2Instantiate accepted a bad instantiation", "how", op);
    if (!f.c) {
        if (live_blocks) fail("a refused fmi2Instantiate kept host blocks", "n", live_blocks);
        return 0;
    }
    while (take(&in, &op) && ops++ < FUZZ_MAX_OPS) {
        switch (op & 15) {
        case 0: case 1: init_calls(&f, op, &in); break;
        case 2: case 3: case 4: do_step(&f, op, &in); break;
        case 5: set_value(&f, (op >> 4) & 3, &in); break;
        case 6: set_value(&f, XT_REAL, &in); break;
        case 7: get_value(&f, op, &in); break;
        case 8: case 9: states(&f, op, &in); break;
        case 10:
            if (seen(fmi2Reset(f.c), "fmi2Reset") == fmi2OK) {
                f.t = 0.0;
                f.initialized = f.error = f.in_init = 0;
            }
            break;
        case 11: seen(fmi2Terminate(f.c), "fmi2Terminate"); break;
        case 12: misc_calls(&f, op); break;
        default: /* a run of grid steps */
            for (int k = 0; k < (op >> 4) + 1; k++) do_step(&f, 0, &in);
            break;
        }
    }
    if (op & 1) { /* the host frees its states, or leaves them to fmi2FreeInstance */
        seen(fmi2FreeFMUstate(f.c, &f.s[0]), "fmi2FreeFMUstate");
        seen(fmi2FreeFMUstate(f.c, &f.s[1]), "fmi2FreeFMUstate");
    }
    fmi2FreeInstance(f.c);
    if (live_blocks != 0)
        fail("fmi2FreeInstance left host blocks allocated", "blocks", (double)live_blocks);
    return 0;
}
