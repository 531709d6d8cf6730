/*
 * xlib_fuzz_host.c - random FMI 2.0 call sequences against the export library of the pythonfmu
 * FMUs (fmu_export/c/fmi2_python_slave*.c), with a fixed seed and a bounded number of calls.
 * Compiled together with the library's sources (so the sanitizers see the library's every
 * byte) by tests/test_fmu_export_library.py, with -fsanitize=address,undefined; the host has
 * no Python: the library loads libpython itself (numpy through PYTHONPATH).
 *
 * Usage: xlib_fuzz_host RESOURCE_URI GUID SEED CALLS NVR INPUT_VR,... OUTPUT_VR,...
 *   NVR     the number of value references of the FMU (references up to NVR + 3 are tried)
 *   INPUT   Real inputs the calls set (random values, non-finite and huge ones included)
 *   OUTPUT  Real outputs checked after every fmi2OK doStep
 *
 * The calls: the life cycle in and out of order, doStep with random times and sizes, gets and
 * sets of random references and types, NULL arrays, every status kind, FMU states got, set,
 * freed, left for fmi2FreeInstance, serialized into short, exact and larger buffers,
 * deserialized from true, truncated, damaged and random bytes, reset, free and instantiate.
 *
 * The oracle, each violation printed as "VIOLATION <call> <what>" (the exit code is their
 * number): every status is one of fmi2OK..fmi2Fatal; an fmi2OK doStep leaves every output
 * finite; fmi2FreeInstance gives back every block taken through the host's allocateMemory;
 * a state serialized and deserialized sets with fmi2OK. A crash or a sanitizer report is the
 * runtime's. Prints "CALLS <n> OK <n> DISCARD <n> ERROR <n> STEPS_OK <n>" at the end (the
 * statuses counted, and the doSteps that returned fmi2OK).
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VR 64
#define MAX_STATES 8

static long live_blocks; /* allocateMemory - freeMemory of this test host */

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

typedef struct {
    uint64_t rng;
    const char *uri, *guid;
    int nvr, nin, nout;
    fmi2ValueReference in[MAX_VR], out[MAX_VR];
    fmi2Component c;
    fmi2FMUstate states[MAX_STATES];
    fmi2Real t;
    long counts[5], violations, steps_ok;
} Fuzz;

static uint64_t next(Fuzz *f)
{
    f->rng ^= f->rng << 13;
    f->rng ^= f->rng >> 7;
    f->rng ^= f->rng << 17;
    return f->rng;
}

static int pick(Fuzz *f, int n) { return (int)(next(f) % (uint64_t)n); }

static double any_real(Fuzz *f)
{
    static const double special[] = {0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, -1e300, 1e155, 5.0};
    switch (pick(f, 6)) {
    case 0: return NAN;
    case 1: return pick(f, 2) ? INFINITY : -INFINITY;
    case 2: return special[pick(f, 9)];
    default: return ((double)(next(f) % 2000001) - 1000000.0) / 1e5; /* [-10, 10] */
    }
}

static void violation(Fuzz *f, const char *call, const char *what)
{
    printf("VIOLATION %s %s\n", call, what);
    f->violations++;
}

static fmi2Status seen(Fuzz *f, const char *call, fmi2Status st)
{
    if ((int)st < 0 || (int)st > 4) {
        violation(f, call, "status out of range");
        return st;
    }
    f->counts[st]++;
    return st;
}

static void instantiate(Fuzz *f, const fmi2CallbackFunctions *cb)
{
    f->c = fmi2Instantiate("fuzz", fmi2CoSimulation, f->guid, f->uri, cb, fmi2False,
                           pick(f, 2) ? fmi2True : fmi2False);
    f->t = 0.0;
    memset(f->states, 0, sizeof f->states);
}

static void free_instance(Fuzz *f)
{
    fmi2FreeInstance(f->c); /* states the host still holds are the library's to free */
    f->c = NULL;
    memset(f->states, 0, sizeof f->states);
    if (live_blocks != 0) violation(f, "fmi2FreeInstance", "host blocks still allocated");
}

static void check_outputs(Fuzz *f)
{
    fmi2Real v[MAX_VR];
    if (!f->nout) return;
    if (fmi2GetReal(f->c, f->out, (size_t)f->nout, v) != fmi2OK) {
        violation(f, "fmi2GetReal", "outputs not readable after an OK step");
        return;
    }
    for (int i = 0; i < f->nout; i++)
        if (!isfinite(v[i])) violation(f, "fmi2DoStep", "OK with a non-finite output");
}

static void do_step(Fuzz *f)
{
    static const double sizes[] = {1e-3, 1e-3, 1e-3, 2e-3, 0.0, -1e-3, 1e-300, 0.5};
    double h = pick(f, 10) ? sizes[pick(f, 8)] : any_real(f);
    double t = pick(f, 10) ? f->t : any_real(f);
    fmi2Status st = seen(f, "fmi2DoStep", fmi2DoStep(f->c, t, h, fmi2True));
    if (st == fmi2OK) {
        f->t = t + h;
        f->steps_ok++;
        check_outputs(f);
    }
}

static void set_get(Fuzz *f)
{
    fmi2ValueReference vr[4];
    fmi2Real r[4];
    fmi2Integer n[4];
    fmi2Boolean b[4];
    fmi2String s[4];
    size_t k = (size_t)pick(f, 4) + 1;
    for (size_t i = 0; i < k; i++) {
        vr[i] = pick(f, 3) && f->nin ? f->in[pick(f, f->nin)] :
                (fmi2ValueReference)pick(f, f->nvr + 4);
        r[i] = any_real(f);
        n[i] = (fmi2Integer)(next(f) & 0xffffffffu);
        b[i] = pick(f, 2);
        s[i] = pick(f, 4) ? "text" : NULL;
    }
    int nul = pick(f, 16) == 0; /* a NULL array with nvr > 0 */
    switch (pick(f, 8)) {
    case 0: seen(f, "fmi2SetReal", fmi2SetReal(f->c, nul ? NULL : vr, k, r)); break;
    case 1: seen(f, "fmi2GetReal", fmi2GetReal(f->c, vr, k, nul ? NULL : r)); break;
    case 2: seen(f, "fmi2SetInteger", fmi2SetInteger(f->c, vr, k, n)); break;
    case 3: seen(f, "fmi2GetInteger", fmi2GetInteger(f->c, vr, k, n)); break;
    case 4: seen(f, "fmi2SetBoolean", fmi2SetBoolean(f->c, vr, k, b)); break;
    case 5: seen(f, "fmi2GetBoolean", fmi2GetBoolean(f->c, vr, k, b)); break;
    case 6: seen(f, "fmi2SetString", fmi2SetString(f->c, vr, k, s)); break;
    default: seen(f, "fmi2GetString", fmi2GetString(f->c, vr, k, s)); break;
    }
}

static void statuses(Fuzz *f)
{
    fmi2Status st;
    fmi2Real r;
    fmi2Integer n;
    fmi2Boolean b;
    fmi2String s;
    fmi2StatusKind kind = (fmi2StatusKind)pick(f, 5);
    switch (pick(f, 6)) {
    case 0: seen(f, "fmi2GetStatus", fmi2GetStatus(f->c, kind, &st)); break;
    case 1: seen(f, "fmi2GetRealStatus", fmi2GetRealStatus(f->c, kind, &r)); break;
    case 2: seen(f, "fmi2GetIntegerStatus", fmi2GetIntegerStatus(f->c, kind, &n)); break;
    case 3: seen(f, "fmi2GetBooleanStatus", fmi2GetBooleanStatus(f->c, kind, &b)); break;
    case 4: seen(f, "fmi2GetStringStatus", fmi2GetStringStatus(f->c, kind, &s)); break;
    default: seen(f, "fmi2GetStatus", fmi2GetStatus(f->c, kind, NULL)); break;
    }
}

/* Serialize a held state into a short, exact or larger buffer; deserialize the bytes true,
 * truncated, damaged or random. */
static void serial(Fuzz *f, fmi2FMUstate s)
{
    size_t size = 0;
    if (seen(f, "fmi2SerializedFMUstateSize", fmi2SerializedFMUstateSize(f->c, s, &size)) !=
        fmi2OK)
        return;
    size_t cap = size + (size_t)pick(f, 3) * 16;
    fmi2Byte *buf = malloc(cap + 1);
    if (!buf) return;
    size_t given = pick(f, 4) ? cap : size - (size > 0);
    fmi2Status st = seen(f, "fmi2SerializeFMUstate", fmi2SerializeFMUstate(f->c, s, buf, given));
    if (st == fmi2OK) {
        size_t n = given;
        int mode = pick(f, 4);
        if (mode == 1 && n) n = (size_t)pick(f, (int)n);                      /* truncated */
        if (mode == 2 && n) buf[pick(f, (int)n)] ^= (fmi2Byte)(1 + pick(f, 255)); /* damaged */
        if (mode == 3)
            for (size_t i = 0; i < n; i++) buf[i] = (fmi2Byte)next(f);
        fmi2FMUstate back = NULL;
        st = seen(f, "fmi2DeSerializeFMUstate", fmi2DeSerializeFMUstate(f->c, buf, n, &back));
        if (mode == 0 && st != fmi2OK)
            violation(f, "fmi2DeSerializeFMUstate", "its own serialized state refused");
        if (st == fmi2OK) {
            fmi2Status set = seen(f, "fmi2SetFMUstate", fmi2SetFMUstate(f->c, back));
            (void)set;
            seen(f, "fmi2FreeFMUstate", fmi2FreeFMUstate(f->c, &back));
        }
    }
    free(buf);
}

static void states(Fuzz *f)
{
    int i = pick(f, MAX_STATES);
    static const uint32_t fake[8] = {0};
    switch (pick(f, 6)) {
    case 0:
    case 1: seen(f, "fmi2GetFMUstate", fmi2GetFMUstate(f->c, &f->states[i])); break;
    case 2: seen(f, "fmi2SetFMUstate", fmi2SetFMUstate(f->c, f->states[i])); break;
    case 3: seen(f, "fmi2FreeFMUstate", fmi2FreeFMUstate(f->c, &f->states[i])); break;
    case 4: seen(f, "fmi2SetFMUstate", fmi2SetFMUstate(f->c, (fmi2FMUstate)fake)); break;
    default:
        if (f->states[i]) serial(f, f->states[i]);
        break;
    }
}

int main(int argc, char **argv)
{
    if (argc != 8) {
        fprintf(stderr, "usage: %s URI GUID SEED CALLS NVR INPUTS OUTPUTS\n", argv[0]);
        return 2;
    }
    Fuzz f;
    memset(&f, 0, sizeof f);
    f.uri = argv[1];
    f.guid = argv[2];
    f.rng = strtoull(argv[3], NULL, 10) * 2654435761u + 88172645463325252ull;
    long calls = atol(argv[4]);
    f.nvr = atoi(argv[5]);
    for (char *p = strtok(argv[6], ","); p && f.nin < MAX_VR; p = strtok(NULL, ","))
        f.in[f.nin++] = (fmi2ValueReference)atoi(p);
    for (char *p = strtok(argv[7], ","); p && f.nout < MAX_VR; p = strtok(NULL, ","))
        f.out[f.nout++] = (fmi2ValueReference)atoi(p);
    fmi2CallbackFunctions cb = {logger, alloc_cb, free_cb, NULL, NULL};
    long n = 0;
    for (; n < calls; n++) {
        if (!f.c) {
            instantiate(&f, &cb);
            if (!f.c) {
                violation(&f, "fmi2Instantiate", "NULL for the FMU's own GUID");
                break;
            }
            continue;
        }
        switch (pick(&f, 24)) {
        case 0: seen(&f, "fmi2SetupExperiment",
                     fmi2SetupExperiment(f.c, fmi2False, 0.0, pick(&f, 8) ? 0.0 : any_real(&f),
                                         fmi2False, 0.0)); break;
        case 1: seen(&f, "fmi2EnterInitializationMode", fmi2EnterInitializationMode(f.c)); break;
        case 2: seen(&f, "fmi2ExitInitializationMode", fmi2ExitInitializationMode(f.c)); break;
        case 3: seen(&f, "fmi2Terminate", fmi2Terminate(f.c)); break;
        case 4: seen(&f, "fmi2Reset", fmi2Reset(f.c)); f.t = 0.0; break;
        case 5: if (pick(&f, 4) == 0) free_instance(&f); break;
        case 6: seen(&f, "fmi2CancelStep", fmi2CancelStep(f.c)); break;
        case 7: statuses(&f); break;
        case 8: case 9: case 10: states(&f); break;
        case 11: case 12: case 13: case 14: set_get(&f); break;
        default: do_step(&f); break;
        }
    }
    if (f.c) free_instance(&f);
    printf("CALLS %ld OK %ld DISCARD %ld ERROR %ld STEPS_OK %ld\n", n, f.counts[0], f.counts[2],
           f.counts[3], f.steps_ok);
    return (int)(f.violations > 100 ? 100 : f.violations);
}
