/*
 * bad_input_host.c - drives one FMI 2.0 Co-Simulation FMU through hostile and out-of-order
 * calls and through many instantiate/step/free cycles. Meant to be compiled together with the
 * FMU's own sources (statically, so the sanitizers see every byte) with
 * -fsanitize=address,undefined by tests/test_native_hosts.py.
 *
 * Usage: bad_input_host GUID key=value ...
 *   input=VR        a Real input (NaN is set into it); omit for an FMU without inputs
 *   output=VR       a Real output (read after steps)
 *   badparam=VR:X   a Real parameter and a value outside its allowed range
 *   integer=VR      an Integer or Boolean variable (for the wrong-type getters); optional
 *   cycles=N        instantiate/initialize/step/free cycles (default 10000)
 *   steps=N         steps per cycle (default 1)
 *
 * Each expectation that fails prints "FAIL <line>: <what>"; the exit code is the number of
 * failed expectations (0 = all held). A crash, a sanitizer report or a leak is the runtime's.
 * The FMU's messages go to a counting logger (printed with -v).
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    int messages;
    int verbose;
    long live_blocks; /* allocateMemory - freeMemory */
} HostEnv;

static void log_cb(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    HostEnv *h = (HostEnv *)env;
    if (h) h->messages++;
    if (h && h->verbose) {
        va_list ap;
        va_start(ap, message);
        fprintf(stderr, "LOG [%s] %d %s: ", name ? name : "?", (int)status,
                category ? category : "");
        vfprintf(stderr, message ? message : "", ap);
        fprintf(stderr, "\n");
        va_end(ap);
    }
}

/* FMI 2.0's allocateMemory/freeMemory carry no environment: this test host counts its live
 * blocks through one pointer set in main before any FMI call (the FMU has no such state). */
static HostEnv *g_env_for_alloc;

static void *alloc_cb(size_t n, size_t size)
{
    void *p = calloc(n, size);
    if (p && g_env_for_alloc) g_env_for_alloc->live_blocks++;
    return p;
}

static void free_cb(void *p)
{
    if (p && g_env_for_alloc) g_env_for_alloc->live_blocks--;
    free(p);
}

static int failures = 0;
#define EXPECT(cond, what)                                                               \
    do {                                                                                 \
        if (!(cond)) {                                                                   \
            printf("FAIL %d: %s\n", __LINE__, what);                                    \
            failures++;                                                                  \
        }                                                                                \
    } while (0)

static const char *guid;
static fmi2CallbackFunctions cb;

static fmi2Component make(const char *name)
{
    return fmi2Instantiate(name, fmi2CoSimulation, guid, "", &cb, fmi2False, fmi2True);
}

static fmi2Component make_initialized(const char *name)
{
    fmi2Component c = make(name);
    if (!c) return NULL;
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) {
        fmi2FreeInstance(c);
        return NULL;
    }
    return c;
}

int main(int argc, char **argv)
{
    static HostEnv env;
    long in_vr = -1, out_vr = -1, bad_vr = -1, int_vr = -1, cycles = 10000, steps = 1;
    double bad_value = 0.0;
    if (argc < 2) {
        fprintf(stderr, "usage: %s GUID key=value ...\n", argv[0]);
        return 100;
    }
    guid = argv[1];
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strncmp(a, "input=", 6)) in_vr = atol(a + 6);
        else if (!strncmp(a, "output=", 7)) out_vr = atol(a + 7);
        else if (!strncmp(a, "integer=", 8)) int_vr = atol(a + 8);
        else if (!strncmp(a, "cycles=", 7)) cycles = atol(a + 7);
        else if (!strncmp(a, "steps=", 6)) steps = atol(a + 6);
        else if (!strncmp(a, "badparam=", 9)) {
            char *colon = strchr(a + 9, ':');
            if (!colon) return 100;
            bad_vr = atol(a + 9);
            bad_value = strtod(colon + 1, NULL);
        } else if (!strcmp(a, "-v")) env.verbose = 1;
        else {
            fprintf(stderr, "unknown argument %s\n", a);
            return 100;
        }
    }
    if (out_vr < 0) {
        fprintf(stderr, "output=VR is required\n");
        return 100;
    }
    g_env_for_alloc = &env;
    cb.logger = log_cb;
    cb.allocateMemory = alloc_cb;
    cb.freeMemory = free_cb;
    cb.stepFinished = NULL;
    cb.componentEnvironment = &env;

    const fmi2ValueReference ovr = (fmi2ValueReference)out_vr;
    fmi2Real r = 0.0;
    fmi2Integer iv = 0;
    fmi2Boolean bv = fmi2False;
    fmi2String sv = NULL;
    fmi2FMUstate state = NULL;

    /* ---- NULL and foreign instance pointers: every function answers, none crashes */
    {
        unsigned char *foreign = (unsigned char *)malloc(256);
        memset(foreign, 0xAB, 256);
        fmi2Component bad[2] = {NULL, (fmi2Component)foreign};
        for (int b = 0; b < 2; b++) {
            fmi2Component c = bad[b];
            EXPECT(fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) > fmi2Warning,
                   "setupExperiment(bad instance)");
            EXPECT(fmi2EnterInitializationMode(c) > fmi2Warning, "enterInit(bad instance)");
            EXPECT(fmi2ExitInitializationMode(c) > fmi2Warning, "exitInit(bad instance)");
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) > fmi2Warning, "doStep(bad instance)");
            EXPECT(fmi2GetReal(c, &ovr, 1, &r) > fmi2Warning, "getReal(bad instance)");
            EXPECT(fmi2SetReal(c, &ovr, 1, &r) > fmi2Warning, "setReal(bad instance)");
            EXPECT(fmi2GetInteger(c, &ovr, 1, &iv) > fmi2Warning, "getInteger(bad instance)");
            EXPECT(fmi2GetBoolean(c, &ovr, 1, &bv) > fmi2Warning, "getBoolean(bad instance)");
            EXPECT(fmi2GetString(c, &ovr, 1, &sv) > fmi2Warning, "getString(bad instance)");
            EXPECT(fmi2GetFMUstate(c, &state) > fmi2Warning, "getFMUstate(bad instance)");
            EXPECT(fmi2Reset(c) > fmi2Warning, "reset(bad instance)");
            EXPECT(fmi2Terminate(c) > fmi2Warning, "terminate(bad instance)");
            EXPECT(fmi2SetDebugLogging(c, fmi2True, 0, NULL) > fmi2Warning,
                   "setDebugLogging(bad instance)");
            fmi2FreeInstance(c); /* must ignore it */
        }
        free(foreign);
    }

    /* ---- instantiate with bad arguments */
    {
        fmi2Component c = fmi2Instantiate("x", fmi2CoSimulation, "{not-the-guid}", "", &cb,
                                          fmi2False, fmi2True);
        EXPECT(c == NULL, "instantiate with a wrong guid returns NULL");
        if (c) fmi2FreeInstance(c);
        c = fmi2Instantiate("x", fmi2ModelExchange, guid, "", &cb, fmi2False, fmi2True);
        EXPECT(c == NULL, "instantiate as ModelExchange returns NULL");
        if (c) fmi2FreeInstance(c);
        c = fmi2Instantiate("x", fmi2CoSimulation, guid, "", NULL, fmi2False, fmi2True);
        EXPECT(c == NULL, "instantiate without callbacks returns NULL");
        if (c) fmi2FreeInstance(c);
        c = fmi2Instantiate(NULL, fmi2CoSimulation, NULL, NULL, &cb, fmi2False, fmi2True);
        EXPECT(c == NULL, "instantiate with NULL name and guid returns NULL");
        if (c) fmi2FreeInstance(c);
    }

    /* ---- calls out of order */
    {
        fmi2Component c = make("order");
        EXPECT(c != NULL, "instantiate");
        if (c) {
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) > fmi2Warning,
                   "doStep before initialization");
            EXPECT(fmi2ExitInitializationMode(c) > fmi2Warning, "exitInit before enterInit");
            EXPECT(fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) == fmi2OK,
                   "setupExperiment after failed calls");
            EXPECT(fmi2EnterInitializationMode(c) == fmi2OK, "enterInit");
            EXPECT(fmi2EnterInitializationMode(c) > fmi2Warning, "enterInit twice");
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) > fmi2Warning,
                   "doStep in initialization mode");
            EXPECT(fmi2ExitInitializationMode(c) == fmi2OK, "exitInit");
            EXPECT(fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) > fmi2Warning,
                   "setupExperiment after initialization");
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) == fmi2OK, "doStep");
            EXPECT(fmi2DoStep(c, 1e-3, -1e-3, fmi2True) > fmi2Warning, "doStep with h < 0");
            EXPECT(fmi2DoStep(c, 1e-3, NAN, fmi2True) > fmi2Warning, "doStep with h = NaN");
            EXPECT(fmi2DoStep(c, NAN, 1e-3, fmi2True) > fmi2Warning, "doStep with t = NaN");
            EXPECT(fmi2Terminate(c) == fmi2OK, "terminate");
            EXPECT(fmi2DoStep(c, 1e-3, 1e-3, fmi2True) > fmi2Warning, "doStep after terminate");
            EXPECT(fmi2GetReal(c, &ovr, 1, &r) == fmi2OK, "getReal after terminate");
            EXPECT(fmi2Reset(c) == fmi2OK, "reset after terminate");
            EXPECT(fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) == fmi2OK &&
                       fmi2EnterInitializationMode(c) == fmi2OK &&
                       fmi2ExitInitializationMode(c) == fmi2OK &&
                       fmi2DoStep(c, 0.0, 1e-3, fmi2True) == fmi2OK,
                   "a full run after reset");
            fmi2FreeInstance(c);
        }
    }

    /* ---- wrong-type and unknown value references; NULL arrays; the instance stays healthy */
    {
        fmi2Component c = make_initialized("types");
        EXPECT(c != NULL, "instantiate + initialize");
        if (c) {
            const fmi2ValueReference unknown = 0x7ffffff0u;
            EXPECT(fmi2GetInteger(c, &ovr, 1, &iv) > fmi2Warning, "getInteger on a Real");
            EXPECT(fmi2GetBoolean(c, &ovr, 1, &bv) > fmi2Warning, "getBoolean on a Real");
            EXPECT(fmi2GetString(c, &ovr, 1, &sv) > fmi2Warning, "getString on a Real");
            EXPECT(fmi2SetInteger(c, &ovr, 1, &iv) > fmi2Warning, "setInteger on a Real");
            EXPECT(fmi2GetReal(c, &unknown, 1, &r) > fmi2Warning, "getReal of an unknown vr");
            EXPECT(fmi2SetReal(c, &unknown, 1, &r) > fmi2Warning, "setReal of an unknown vr");
            EXPECT(fmi2GetReal(c, NULL, 1, &r) > fmi2Warning, "getReal with vr = NULL");
            EXPECT(fmi2GetReal(c, &ovr, 1, NULL) > fmi2Warning, "getReal with value = NULL");
            EXPECT(fmi2GetReal(c, &ovr, 0, NULL) <= fmi2Warning, "getReal of nothing");
            EXPECT(fmi2SetReal(c, &ovr, 1, &r) > fmi2Warning, "setReal of an output");
            if (int_vr >= 0) {
                const fmi2ValueReference ivr = (fmi2ValueReference)int_vr;
                EXPECT(fmi2GetReal(c, &ivr, 1, &r) > fmi2Warning,
                       "getReal on an Integer/Boolean");
            }
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) == fmi2OK, "doStep after the errors");
            EXPECT(fmi2GetReal(c, &ovr, 1, &r) == fmi2OK && isfinite(r),
                   "getReal after the errors");
            fmi2Terminate(c);
            fmi2FreeInstance(c);
        }
    }

    /* ---- bad parameter: refused at the set or at exitInitializationMode */
    if (bad_vr >= 0) {
        fmi2Component c = make("badparam");
        EXPECT(c != NULL, "instantiate");
        if (c) {
            const fmi2ValueReference bvr = (fmi2ValueReference)bad_vr;
            fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0);
            fmi2Status s1 = fmi2SetReal(c, &bvr, 1, &bad_value);
            fmi2Status s2 = fmi2EnterInitializationMode(c);
            fmi2Status s3 = s2 <= fmi2Warning ? fmi2ExitInitializationMode(c) : s2;
            EXPECT(s1 > fmi2Warning || s2 > fmi2Warning || s3 > fmi2Warning,
                   "a bad parameter is refused");
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) > fmi2Warning,
                   "no step after a refused parameter");
            fmi2FreeInstance(c);
        }
        fmi2Real nan = NAN;
        c = make("nanparam");
        if (c) {
            const fmi2ValueReference bvr = (fmi2ValueReference)bad_vr;
            fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0);
            fmi2Status s1 = fmi2SetReal(c, &bvr, 1, &nan);
            fmi2Status s2 = fmi2EnterInitializationMode(c);
            fmi2Status s3 = s2 <= fmi2Warning ? fmi2ExitInitializationMode(c) : s2;
            EXPECT(s1 > fmi2Warning || s2 > fmi2Warning || s3 > fmi2Warning,
                   "a NaN parameter is refused");
            fmi2FreeInstance(c);
        }
    }

    /* ---- NaN input: discard, latched; other instances unaffected */
    if (in_vr >= 0) {
        fmi2Component c = make_initialized("nan");
        fmi2Component other = make_initialized("other");
        EXPECT(c != NULL && other != NULL, "two instances");
        if (c && other) {
            const fmi2ValueReference ivr = (fmi2ValueReference)in_vr;
            fmi2Real nan = NAN, inf = INFINITY, zero = 0.0;
            fmi2Status s1 = fmi2SetReal(c, &ivr, 1, &nan);
            fmi2Status s2 = s1 <= fmi2Warning ? fmi2DoStep(c, 0.0, 1e-3, fmi2True) : s1;
            EXPECT(s2 == fmi2Discard || s2 == fmi2Error, "a NaN input gives discard/error");
            EXPECT(fmi2SetReal(c, &ivr, 1, &zero) <= fmi2Error, "set a finite input again");
            EXPECT(fmi2DoStep(c, 1e-3, 1e-3, fmi2True) > fmi2Warning, "the failure is latched");
            EXPECT(fmi2GetReal(c, &ovr, 1, &r) <= fmi2Error, "getReal after the failure");
            EXPECT(fmi2DoStep(other, 0.0, 1e-3, fmi2True) == fmi2OK,
                   "another instance still steps");
            fmi2Status s3 = fmi2SetReal(other, &ivr, 1, &inf);
            fmi2Status s4 = s3 <= fmi2Warning ? fmi2DoStep(other, 1e-3, 1e-3, fmi2True) : s3;
            EXPECT(s4 == fmi2Discard || s4 == fmi2Error, "an inf input gives discard/error");
            EXPECT(fmi2Reset(c) == fmi2OK && fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False,
                                                                 0) == fmi2OK &&
                       fmi2EnterInitializationMode(c) == fmi2OK &&
                       fmi2ExitInitializationMode(c) == fmi2OK &&
                       fmi2DoStep(c, 0.0, 1e-3, fmi2True) == fmi2OK,
                   "reset clears the latched failure");
        }
        if (c) fmi2FreeInstance(c);
        if (other) fmi2FreeInstance(other);
    }

    /* ---- FMU states: NULL, foreign, garbage; a valid round trip replays bit-identically */
    {
        fmi2Component c = make_initialized("state");
        EXPECT(c != NULL, "instantiate + initialize");
        if (c) {
            unsigned char *foreign = (unsigned char *)malloc(256);
            memset(foreign, 0xCD, 256);
            EXPECT(fmi2GetFMUstate(c, NULL) > fmi2Warning, "getFMUstate(NULL)");
            EXPECT(fmi2SetFMUstate(c, NULL) > fmi2Warning, "setFMUstate(NULL)");
            EXPECT(fmi2SetFMUstate(c, (fmi2FMUstate)foreign) > fmi2Warning,
                   "setFMUstate(foreign)");
            fmi2FMUstate fs = (fmi2FMUstate)foreign;
            EXPECT(fmi2FreeFMUstate(c, &fs) > fmi2Warning, "freeFMUstate(foreign)");
            size_t size = 0;
            /* the size of a fixed-size state needs no dereference: any status, no crash */
            fmi2SerializedFMUstateSize(c, (fmi2FMUstate)foreign, &size);
            EXPECT(fmi2SerializedFMUstateSize(c, state, NULL) > fmi2Warning,
                   "serializedFMUstateSize(size = NULL)");
            free(foreign);

            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True) == fmi2OK, "step 1");
            state = NULL;
            EXPECT(fmi2GetFMUstate(c, &state) == fmi2OK && state, "getFMUstate");
            EXPECT(fmi2SerializedFMUstateSize(c, state, &size) == fmi2OK && size > 0,
                   "serializedFMUstateSize");
            unsigned char *buf = (unsigned char *)malloc(size ? size : 1);
            EXPECT(fmi2SerializeFMUstate(c, state, (fmi2Byte *)buf, size) == fmi2OK,
                   "serializeFMUstate");
            unsigned char *shortbuf = (unsigned char *)malloc(size / 2 + 1);
            EXPECT(fmi2SerializeFMUstate(c, state, (fmi2Byte *)shortbuf, size / 2) >
                       fmi2Warning,
                   "serializeFMUstate into a short buffer");
            free(shortbuf);
            double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
            for (int k = 0; k < 3; k++) {
                fmi2DoStep(c, (k + 1) * 1e-3, 1e-3, fmi2True);
                fmi2GetReal(c, &ovr, 1, &a[k]);
            }
            EXPECT(fmi2SetFMUstate(c, state) == fmi2OK, "setFMUstate");
            for (int k = 0; k < 3; k++) {
                fmi2DoStep(c, (k + 1) * 1e-3, 1e-3, fmi2True);
                fmi2GetReal(c, &ovr, 1, &b[k]);
            }
            EXPECT(memcmp(a, b, sizeof a) == 0, "replay after setFMUstate is bit-identical");

            /* garbage, truncated and corrupted serializations */
            unsigned char *junk = (unsigned char *)malloc(size + 64);
            unsigned int seed = 12345u;
            for (size_t i = 0; i < size + 64; i++) {
                seed = seed * 1103515245u + 12345u;
                junk[i] = (unsigned char)(seed >> 16);
            }
            fmi2FMUstate ds = NULL;
            EXPECT(fmi2DeSerializeFMUstate(c, (fmi2Byte *)junk, size, &ds) > fmi2Warning,
                   "deserialize random bytes");
            if (ds) fmi2FreeFMUstate(c, &ds);
            ds = NULL;
            EXPECT(fmi2DeSerializeFMUstate(c, (fmi2Byte *)buf, size / 2, &ds) > fmi2Warning,
                   "deserialize a truncated state");
            if (ds) fmi2FreeFMUstate(c, &ds);
            ds = NULL;
            EXPECT(fmi2DeSerializeFMUstate(c, (fmi2Byte *)junk, 0, &ds) > fmi2Warning,
                   "deserialize zero bytes");
            if (ds) fmi2FreeFMUstate(c, &ds);
            ds = NULL;
            EXPECT(fmi2DeSerializeFMUstate(c, NULL, size, &ds) > fmi2Warning,
                   "deserialize NULL");
            if (ds) fmi2FreeFMUstate(c, &ds);
            ds = NULL;
            memcpy(junk, buf, size);
            junk[size / 2] ^= 0x5a; /* one flipped byte in the middle */
            junk[size - 1] ^= 0x5a;
            fmi2Status sc = fmi2DeSerializeFMUstate(c, (fmi2Byte *)junk, size, &ds);
            if (sc <= fmi2Warning && ds) { /* accepted: must still be usable, never crash */
                fmi2SetFMUstate(c, ds);
                fmi2DoStep(c, 1e-3, 1e-3, fmi2True);
                fmi2GetReal(c, &ovr, 1, &r);
                fmi2FreeFMUstate(c, &ds);
                fmi2SetFMUstate(c, state);
            }
            ds = NULL;
            EXPECT(fmi2DeSerializeFMUstate(c, (fmi2Byte *)buf, size, &ds) == fmi2OK && ds,
                   "deserialize the valid state");
            if (ds) {
                EXPECT(fmi2SetFMUstate(c, ds) == fmi2OK, "setFMUstate(deserialized)");
                for (int k = 0; k < 3; k++) {
                    fmi2DoStep(c, (k + 1) * 1e-3, 1e-3, fmi2True);
                    fmi2GetReal(c, &ovr, 1, &b[k]);
                }
                EXPECT(memcmp(a, b, sizeof a) == 0, "replay after deserialize is bit-identical");
                EXPECT(fmi2FreeFMUstate(c, &ds) == fmi2OK && ds == NULL, "freeFMUstate");
            }
            /* a state of another instance is foreign to this one */
            fmi2Component c2 = make_initialized("state2");
            if (c2) {
                EXPECT(fmi2SetFMUstate(c2, state) > fmi2Warning,
                       "setFMUstate with another instance's state");
                fmi2FreeInstance(c2);
            }
            EXPECT(fmi2FreeFMUstate(c, &state) == fmi2OK, "freeFMUstate");
            fmi2FMUstate none = NULL;
            EXPECT(fmi2FreeFMUstate(c, &none) <= fmi2Warning, "freeFMUstate(NULL state)");
            free(junk);
            free(buf);
            fmi2Terminate(c);
            fmi2FreeInstance(c);
        }
    }

    /* ---- a state left allocated is freed with its instance (no leak) */
    {
        fmi2Component c = make_initialized("leftover");
        if (c) {
            fmi2FMUstate s = NULL;
            fmi2GetFMUstate(c, &s);
            fmi2FreeInstance(c);
        }
    }

    /* ---- cycles */
    long done = 0;
    for (long k = 0; k < cycles; k++) {
        fmi2Component c = make_initialized("cycle");
        if (!c) break;
        int ok = 1;
        for (long j = 0; j < steps && ok; j++)
            ok = fmi2DoStep(c, (double)j * 1e-3, 1e-3, fmi2True) == fmi2OK;
        ok = ok && fmi2GetReal(c, &ovr, 1, &r) == fmi2OK;
        fmi2Terminate(c);
        fmi2FreeInstance(c);
        if (!ok) break;
        done++;
    }
    EXPECT(done == cycles, "every instantiate/step/free cycle succeeded");
    EXPECT(env.live_blocks == 0, "every block allocated through allocateMemory was freed");
    printf("CYCLES %ld\nMESSAGES %d\nLIVE_BLOCKS %ld\nFAILURES %d\n", done, env.messages,
           env.live_blocks, failures);
    return failures;
}
