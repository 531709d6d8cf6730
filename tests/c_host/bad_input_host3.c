/*
 * bad_input_host3.c - the FMI 3.0 twin of bad_input_host.c: drives one FMI 3.0 Co-Simulation
 * FMU through hostile and out-of-order calls and many instantiate/step/free cycles. Compiled
 * together with the FMU's own sources under -fsanitize=address,undefined by
 * tests/test_native_hosts.py.
 *
 * Usage: bad_input_host3 TOKEN key=value ...   (keys as bad_input_host.c: input=, output=,
 *        badparam=VR:X, integer= (an Int32 or Boolean variable), cycles=, steps=, -v)
 * Each failed expectation prints "FAIL <line>: <what>"; the exit code is their number.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

typedef struct {
    int messages;
    int verbose;
} HostEnv;

static void log_cb(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    HostEnv *h = (HostEnv *)env;
    if (h) h->messages++;
    if (h && h->verbose)
        fprintf(stderr, "LOG %d %s: %s\n", (int)status, category ? category : "",
                message ? message : "");
}

static int failures = 0;
#define EXPECT(cond, what)                                                               \
    do {                                                                                 \
        if (!(cond)) {                                                                   \
            printf("FAIL %d: %s\n", __LINE__, what);                                    \
            failures++;                                                                  \
        }                                                                                \
    } while (0)

typedef struct {
    const char *token;
    HostEnv *env;
} Ctx;

static fmi3Instance make(const Ctx *x, const char *name)
{
    return fmi3InstantiateCoSimulation(name, x->token, NULL, fmi3False, fmi3True, fmi3False,
                                       fmi3False, NULL, 0, x->env, log_cb, NULL);
}

static fmi3Status step(fmi3Instance c, double t, double h)
{
    fmi3Boolean ev = fmi3False, term = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    return fmi3DoStep(c, t, h, fmi3True, &ev, &term, &early, &last);
}

static fmi3Instance make_initialized(const Ctx *x, const char *name)
{
    fmi3Instance c = make(x, name);
    if (!c) return NULL;
    if (fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK ||
        fmi3ExitInitializationMode(c) != fmi3OK) {
        fmi3FreeInstance(c);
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
        fprintf(stderr, "usage: %s TOKEN key=value ...\n", argv[0]);
        return 100;
    }
    Ctx x = {argv[1], &env};
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strncmp(a, "input=", 6)) in_vr = atol(a + 6);
        else if (!strncmp(a, "output=", 7)) out_vr = atol(a + 7);
        else if (!strncmp(a, "integer=", 8)) int_vr = atol(a + 8);
        else if (!strncmp(a, "cycles=", 7)) cycles = atol(a + 7);
        else if (!strncmp(a, "steps=", 6)) steps = atol(a + 6);
        else if (!strncmp(a, "badparam=", 9)) {
            const char *colon = strchr(a + 9, ':');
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
    const fmi3ValueReference ovr = (fmi3ValueReference)out_vr;
    fmi3Float64 r = 0.0;
    fmi3Int32 iv = 0;
    fmi3Boolean bv = fmi3False;
    fmi3String sv = NULL;
    fmi3FMUState state = NULL;

    /* ---- NULL and foreign instance pointers */
    {
        unsigned char *foreign = (unsigned char *)malloc(256);
        memset(foreign, 0xAB, 256);
        fmi3Instance bad[2] = {NULL, (fmi3Instance)foreign};
        for (int b = 0; b < 2; b++) {
            fmi3Instance c = bad[b];
            EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0) > fmi3Warning,
                   "enterInit(bad instance)");
            EXPECT(fmi3ExitInitializationMode(c) > fmi3Warning, "exitInit(bad instance)");
            EXPECT(step(c, 0.0, 1e-3) > fmi3Warning, "doStep(bad instance)");
            EXPECT(fmi3GetFloat64(c, &ovr, 1, &r, 1) > fmi3Warning, "getFloat64(bad instance)");
            EXPECT(fmi3SetFloat64(c, &ovr, 1, &r, 1) > fmi3Warning, "setFloat64(bad instance)");
            EXPECT(fmi3GetInt32(c, &ovr, 1, &iv, 1) > fmi3Warning, "getInt32(bad instance)");
            EXPECT(fmi3GetBoolean(c, &ovr, 1, &bv, 1) > fmi3Warning, "getBoolean(bad instance)");
            EXPECT(fmi3GetString(c, &ovr, 1, &sv, 1) > fmi3Warning, "getString(bad instance)");
            EXPECT(fmi3GetFMUState(c, &state) > fmi3Warning, "getFMUState(bad instance)");
            EXPECT(fmi3Reset(c) > fmi3Warning, "reset(bad instance)");
            EXPECT(fmi3Terminate(c) > fmi3Warning, "terminate(bad instance)");
            fmi3FreeInstance(c); /* must ignore it */
        }
        free(foreign);
    }

    /* ---- instantiate with bad arguments */
    {
        fmi3Instance c = fmi3InstantiateCoSimulation("x", "{not-the-token}", NULL, fmi3False,
                                                     fmi3True, fmi3False, fmi3False, NULL, 0,
                                                     &env, log_cb, NULL);
        EXPECT(c == NULL, "instantiate with a wrong token returns NULL");
        if (c) fmi3FreeInstance(c);
        c = fmi3InstantiateCoSimulation(NULL, NULL, NULL, fmi3False, fmi3True, fmi3False,
                                        fmi3False, NULL, 0, &env, log_cb, NULL);
        EXPECT(c == NULL, "instantiate with NULL name and token returns NULL");
        if (c) fmi3FreeInstance(c);
    }

    /* ---- calls out of order */
    {
        fmi3Instance c = make(&x, "order");
        EXPECT(c != NULL, "instantiate");
        if (c) {
            EXPECT(step(c, 0.0, 1e-3) > fmi3Warning, "doStep before initialization");
            EXPECT(fmi3ExitInitializationMode(c) > fmi3Warning, "exitInit before enterInit");
            EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0) == fmi3OK,
                   "enterInit after failed calls");
            EXPECT(step(c, 0.0, 1e-3) > fmi3Warning, "doStep in initialization mode");
            EXPECT(fmi3ExitInitializationMode(c) == fmi3OK, "exitInit");
            EXPECT(step(c, 0.0, 1e-3) == fmi3OK, "doStep");
            EXPECT(step(c, 1e-3, -1e-3) > fmi3Warning, "doStep with h < 0");
            EXPECT(step(c, 1e-3, NAN) > fmi3Warning, "doStep with h = NaN");
            EXPECT(fmi3Terminate(c) == fmi3OK, "terminate");
            EXPECT(step(c, 1e-3, 1e-3) > fmi3Warning, "doStep after terminate");
            EXPECT(fmi3Reset(c) == fmi3OK, "reset after terminate");
            EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0) == fmi3OK &&
                       fmi3ExitInitializationMode(c) == fmi3OK && step(c, 0.0, 1e-3) == fmi3OK,
                   "a full run after reset");
            fmi3FreeInstance(c);
        }
    }

    /* ---- wrong types, unknown value references, NULL arrays, wrong counts */
    {
        fmi3Instance c = make_initialized(&x, "types");
        EXPECT(c != NULL, "instantiate + initialize");
        if (c) {
            const fmi3ValueReference unknown = 0x7ffffff0u;
            fmi3Float64 two[2] = {0, 0};
            EXPECT(fmi3GetInt32(c, &ovr, 1, &iv, 1) > fmi3Warning, "getInt32 on a Float64");
            EXPECT(fmi3GetBoolean(c, &ovr, 1, &bv, 1) > fmi3Warning, "getBoolean on a Float64");
            EXPECT(fmi3GetString(c, &ovr, 1, &sv, 1) > fmi3Warning, "getString on a Float64");
            EXPECT(fmi3GetFloat32(c, &ovr, 1, (fmi3Float32 *)&iv, 1) > fmi3Warning,
                   "getFloat32 on a Float64");
            EXPECT(fmi3GetFloat64(c, &unknown, 1, &r, 1) > fmi3Warning,
                   "getFloat64 of an unknown vr");
            EXPECT(fmi3GetFloat64(c, NULL, 1, &r, 1) > fmi3Warning, "getFloat64 with vr = NULL");
            EXPECT(fmi3GetFloat64(c, &ovr, 1, NULL, 1) > fmi3Warning,
                   "getFloat64 with values = NULL");
            EXPECT(fmi3GetFloat64(c, &ovr, 1, two, 2) > fmi3Warning,
                   "getFloat64 with nValues != the scalars' count");
            EXPECT(fmi3SetFloat64(c, &ovr, 1, &r, 1) > fmi3Warning, "setFloat64 of an output");
            if (int_vr >= 0) {
                const fmi3ValueReference ivr = (fmi3ValueReference)int_vr;
                EXPECT(fmi3GetFloat64(c, &ivr, 1, &r, 1) > fmi3Warning,
                       "getFloat64 on an Int32/Boolean");
            }
            EXPECT(step(c, 0.0, 1e-3) == fmi3OK, "doStep after the errors");
            EXPECT(fmi3GetFloat64(c, &ovr, 1, &r, 1) == fmi3OK && isfinite(r),
                   "getFloat64 after the errors");
            fmi3Terminate(c);
            fmi3FreeInstance(c);
        }
    }

    /* ---- bad and NaN parameters */
    if (bad_vr >= 0) {
        const fmi3ValueReference bvr = (fmi3ValueReference)bad_vr;
        fmi3Float64 values[2] = {bad_value, NAN};
        for (int k = 0; k < 2; k++) {
            fmi3Instance c = make(&x, "badparam");
            EXPECT(c != NULL, "instantiate");
            if (!c) continue;
            fmi3Status s1 = fmi3SetFloat64(c, &bvr, 1, &values[k], 1);
            fmi3Status s2 = fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0);
            fmi3Status s3 = s2 <= fmi3Warning ? fmi3ExitInitializationMode(c) : s2;
            EXPECT(s1 > fmi3Warning || s2 > fmi3Warning || s3 > fmi3Warning,
                   k ? "a NaN parameter is refused" : "a bad parameter is refused");
            EXPECT(step(c, 0.0, 1e-3) > fmi3Warning, "no step after a refused parameter");
            fmi3FreeInstance(c);
        }
    }

    /* ---- NaN input: discard, latched; another instance unaffected; reset clears */
    if (in_vr >= 0) {
        fmi3Instance c = make_initialized(&x, "nan");
        fmi3Instance other = make_initialized(&x, "other");
        EXPECT(c != NULL && other != NULL, "two instances");
        if (c && other) {
            const fmi3ValueReference ivr = (fmi3ValueReference)in_vr;
            fmi3Float64 nan = NAN, zero = 0.0;
            fmi3Status s1 = fmi3SetFloat64(c, &ivr, 1, &nan, 1);
            fmi3Status s2 = s1 <= fmi3Warning ? step(c, 0.0, 1e-3) : s1;
            EXPECT(s2 == fmi3Discard || s2 == fmi3Error, "a NaN input gives discard/error");
            fmi3SetFloat64(c, &ivr, 1, &zero, 1);
            EXPECT(step(c, 1e-3, 1e-3) > fmi3Warning, "the failure is latched");
            EXPECT(step(other, 0.0, 1e-3) == fmi3OK, "another instance still steps");
            EXPECT(fmi3Reset(c) == fmi3OK &&
                       fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0) == fmi3OK &&
                       fmi3ExitInitializationMode(c) == fmi3OK && step(c, 0.0, 1e-3) == fmi3OK,
                   "reset clears the latched failure");
        }
        if (c) fmi3FreeInstance(c);
        if (other) fmi3FreeInstance(other);
    }

    /* ---- FMU states */
    {
        fmi3Instance c = make_initialized(&x, "state");
        EXPECT(c != NULL, "instantiate + initialize");
        if (c) {
            unsigned char *foreign = (unsigned char *)malloc(256);
            memset(foreign, 0xCD, 256);
            EXPECT(fmi3GetFMUState(c, NULL) > fmi3Warning, "getFMUState(NULL)");
            EXPECT(fmi3SetFMUState(c, NULL) > fmi3Warning, "setFMUState(NULL)");
            EXPECT(fmi3SetFMUState(c, (fmi3FMUState)foreign) > fmi3Warning,
                   "setFMUState(foreign)");
            fmi3FMUState fs = (fmi3FMUState)foreign;
            EXPECT(fmi3FreeFMUState(c, &fs) > fmi3Warning, "freeFMUState(foreign)");
            free(foreign);
            EXPECT(step(c, 0.0, 1e-3) == fmi3OK, "step 1");
            EXPECT(fmi3GetFMUState(c, &state) == fmi3OK && state, "getFMUState");
            size_t size = 0;
            EXPECT(fmi3SerializedFMUStateSize(c, state, &size) == fmi3OK && size > 0,
                   "serializedFMUStateSize");
            unsigned char *buf = (unsigned char *)malloc(size ? size : 1);
            EXPECT(fmi3SerializeFMUState(c, state, buf, size) == fmi3OK, "serializeFMUState");
            unsigned char *shortbuf = (unsigned char *)malloc(size / 2 + 1);
            EXPECT(fmi3SerializeFMUState(c, state, shortbuf, size / 2) > fmi3Warning,
                   "serializeFMUState into a short buffer");
            free(shortbuf);
            double a[3], b[3];
            for (int k = 0; k < 3; k++) {
                step(c, (k + 1) * 1e-3, 1e-3);
                fmi3GetFloat64(c, &ovr, 1, &a[k], 1);
            }
            unsigned char *junk = (unsigned char *)malloc(size + 64);
            unsigned int seed = 777u;
            for (size_t i = 0; i < size + 64; i++) {
                seed = seed * 1103515245u + 12345u;
                junk[i] = (unsigned char)(seed >> 16);
            }
            fmi3FMUState ds = NULL;
            EXPECT(fmi3DeserializeFMUState(c, junk, size, &ds) > fmi3Warning,
                   "deserialize random bytes");
            if (ds) fmi3FreeFMUState(c, &ds);
            ds = NULL;
            EXPECT(fmi3DeserializeFMUState(c, buf, size / 2, &ds) > fmi3Warning,
                   "deserialize a truncated state");
            if (ds) fmi3FreeFMUState(c, &ds);
            ds = NULL;
            EXPECT(fmi3DeserializeFMUState(c, NULL, size, &ds) > fmi3Warning,
                   "deserialize NULL");
            if (ds) fmi3FreeFMUState(c, &ds);
            ds = NULL;
            memcpy(junk, buf, size);
            junk[size / 2] ^= 0x5a;
            fmi3Status sc = fmi3DeserializeFMUState(c, junk, size, &ds);
            if (sc <= fmi3Warning && ds) fmi3FreeFMUState(c, &ds);
            ds = NULL;
            EXPECT(fmi3DeserializeFMUState(c, buf, size, &ds) == fmi3OK && ds,
                   "deserialize the valid state");
            if (ds) {
                EXPECT(fmi3SetFMUState(c, ds) == fmi3OK, "setFMUState(deserialized)");
                for (int k = 0; k < 3; k++) {
                    step(c, (k + 1) * 1e-3, 1e-3);
                    fmi3GetFloat64(c, &ovr, 1, &b[k], 1);
                }
                EXPECT(memcmp(a, b, sizeof a) == 0, "replay after deserialize is bit-identical");
                fmi3FreeFMUState(c, &ds);
            }
            fmi3Instance c2 = make_initialized(&x, "state2");
            if (c2) {
                EXPECT(fmi3SetFMUState(c2, state) > fmi3Warning,
                       "setFMUState with another instance's state");
                fmi3FreeInstance(c2);
            }
            EXPECT(fmi3FreeFMUState(c, &state) == fmi3OK, "freeFMUState");
            free(junk);
            free(buf);
            fmi3Terminate(c);
            fmi3FreeInstance(c);
        }
    }

    /* ---- a state left allocated is freed with its instance */
    {
        fmi3Instance c = make_initialized(&x, "leftover");
        if (c) {
            fmi3FMUState s = NULL;
            fmi3GetFMUState(c, &s);
            fmi3FreeInstance(c);
        }
    }

    long done = 0;
    for (long k = 0; k < cycles; k++) {
        fmi3Instance c = make_initialized(&x, "cycle");
        if (!c) break;
        int ok = 1;
        for (long j = 0; j < steps && ok; j++) ok = step(c, (double)j * 1e-3, 1e-3) == fmi3OK;
        ok = ok && fmi3GetFloat64(c, &ovr, 1, &r, 1) == fmi3OK;
        fmi3Terminate(c);
        fmi3FreeInstance(c);
        if (!ok) break;
        done++;
    }
    EXPECT(done == cycles, "every instantiate/step/free cycle succeeded");
    printf("CYCLES %ld\nMESSAGES %d\nFAILURES %d\n", done, env.messages, failures);
    return failures;
}
