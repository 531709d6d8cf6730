/* fuzz_fmi.c - a libFuzzer harness over FMI call sequences, FMU states and parameters of one
 * native FMU, linked statically with the FMU's shipped sources. One source, compiled twice:
 * -DFUZZ_FMI=2 (fmi2Functions) or -DFUZZ_FMI=3 (fmi3Functions), with
 *   clang -fsanitize=fuzzer,address,undefined -I<fmu>/sources -I<fmpy c-code> fuzz_fmi.c \
 *         <the FMU's source files> -lm
 * The input is a program of byte-coded operations (set a Real/Integer/Boolean variable to a
 * drawn value, step with a drawn t and h, get/set/serialize/forge/deserialize a state, reset,
 * terminate). Oracle (abort on violation, so libFuzzer records the input):
 *  - after every OK doStep, every Real output is finite; after the last step of a program
 *    when it was OK and after OK steps the program marks (op bit 0x40; serializing at every
 *    step would cost most of the executions), every double of the FMU's own state's model
 *    block (learned parameters, rates, integrals, gains, arm state, delay line) is finite,
 *    and the FMU accepts that state back (deserializes it: its own checks of every value's
 *    range). The block's integer words (counters, generator states: any bit pattern) are
 *    not doubles: -DFUZZ_STATE_INTEGERS=from,to,... lists their byte ranges;
 *  - a forged serialized state (a valid checksum over forged bytes) that is accepted leaves an
 *    instance whose outputs are finite and whose next OK step is healthy;
 *  - no doStep takes more than FUZZ_STEP_CPU_S of processor time (every step is bounded);
 *  - ASan/UBSan: no memory error, no undefined behaviour.
 * The variable table (MODEL_VARIABLES of model_variables.h) tells the harness every variable.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "model.h"

#if FUZZ_FMI == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

#ifndef FUZZ_STATE_INTEGERS
#define FUZZ_STATE_INTEGERS 0, 0
#endif

#define FUZZ_STEP_CPU_S 1.0
#define FUZZ_MAX_OPS 64

typedef struct {
    const uint8_t *p;
    size_t n;
} Input;

static int take(Input *in, uint8_t *b)
{
    if (in->n == 0) return 0;
    *b = *in->p++;
    in->n--;
    return 1;
}

static double take_real(Input *in)
{
    static const double special[16] = {0.0, 1.0, -1.0, 1e-3, 0.5, 1e155, -1e155, 1e300,
                                       -1e300, DBL_MAX, -DBL_MAX, 5e-324, 1e-10, 1e4, 5.0,
                                       -0.0};
    uint8_t b = 0;
    double x;
    take(in, &b);
    if (b < 0xF0 || in->n < 8) return b < 0xF0 ? special[b & 15] * (1.0 + (b >> 4) / 16.0)
                                               : (double)b;
    memcpy(&x, in->p, 8);
    in->p += 8;
    in->n -= 8;
    return x;
}

static void quiet_log(const char *msg) { (void)msg; }

#if FUZZ_FMI == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    (void)name;
    (void)status;
    (void)category;
    quiet_log(message);
}
typedef fmi2Component Inst;
typedef fmi2FMUstate State;
#define OK_ fmi2OK
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    (void)env;
    (void)status;
    (void)category;
    quiet_log(message);
}
typedef fmi3Instance Inst;
typedef fmi3FMUState State;
#define OK_ fmi3OK
#endif

static void fail(const char *what, const char *name, double value)
{
    /* on stdout: the suite runs libFuzzer with -close_fd_mask=2 (the FMUs' stderr is loud) */
    printf("FUZZ ORACLE: %s (%s = %.17g)\n", what, name, value);
    fflush(stdout);
    abort();
}

static Inst make(void)
{
#if FUZZ_FMI == 2
    static const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    return fmi2Instantiate("fuzz", fmi2CoSimulation, MODEL_INSTANTIATION_TOKEN, NULL, &cb,
                           fmi2False, fmi2False);
#else
    return fmi3InstantiateCoSimulation("fuzz", MODEL_INSTANTIATION_TOKEN, NULL, fmi3False,
                                       fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger,
                                       NULL);
#endif
}

static int get_real(Inst c, unsigned int vr, double *x)
{
#if FUZZ_FMI == 2
    return fmi2GetReal(c, &vr, 1, x);
#else
    return fmi3GetFloat64(c, &vr, 1, x, 1);
#endif
}

static int set_real(Inst c, unsigned int vr, double x)
{
#if FUZZ_FMI == 2
    return fmi2SetReal(c, &vr, 1, &x);
#else
    return fmi3SetFloat64(c, &vr, 1, &x, 1);
#endif
}

static int set_int(Inst c, unsigned int vr, int x)
{
#if FUZZ_FMI == 2
    return fmi2SetInteger(c, &vr, 1, &x);
#else
    int32_t y = x;
    return fmi3SetInt32(c, &vr, 1, &y, 1);
#endif
}

static int set_bool(Inst c, unsigned int vr, int x)
{
#if FUZZ_FMI == 2
    fmi2Boolean b = x;
    return fmi2SetBoolean(c, &vr, 1, &b);
#else
    fmi3Boolean b = x != 0;
    return fmi3SetBoolean(c, &vr, 1, &b, 1);
#endif
}

static int init(Inst c, double t0)
{
#if FUZZ_FMI == 2
    if (fmi2SetupExperiment(c, fmi2False, 0.0, t0, fmi2False, 0.0) != fmi2OK) return 1;
    if (fmi2EnterInitializationMode(c) != fmi2OK) return 1;
    return fmi2ExitInitializationMode(c) > fmi2Warning;
#else
    if (fmi3EnterInitializationMode(c, fmi3False, 0.0, t0, fmi3False, 0.0) != fmi3OK) return 1;
    return fmi3ExitInitializationMode(c) > fmi3Warning;
#endif
}

static int do_step(Inst c, double t, double h)
{
    const clock_t start = clock();
    int st;
#if FUZZ_FMI == 2
    st = fmi2DoStep(c, t, h, fmi2True);
#else
    fmi3Boolean ev = fmi3False, term = fmi3False, early = fmi3False;
    double last = 0.0;
    st = fmi3DoStep(c, t, h, fmi3True, &ev, &term, &early, &last);
    if (st == fmi3OK && !isfinite(last)) fail("lastSuccessfulTime not finite", "t", t);
#endif
    if ((double)(clock() - start) / CLOCKS_PER_SEC > FUZZ_STEP_CPU_S)
        fail("a doStep took longer than the bound", "h", h);
    return st;
}

static void outputs_finite(Inst c, const char *when)
{
    int i;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const ModelVariable *v = &MODEL_VARIABLES[i];
        double x = 0.0;
        if (v->type != MODEL_REAL || v->causality != MODEL_OUTPUT) continue;
        if (get_real(c, v->vr, &x) != OK_) fail(when, v->name, NAN);
        if (!isfinite(x)) fail(when, v->name, x);
    }
}

static int get_state(Inst c, State *s);
static void free_state(Inst c, State *s);

/* Byte ranges [from, to) of the model block that hold integers (FUZZ_STATE_INTEGERS). */
static const size_t STATE_INTEGERS[] = {FUZZ_STATE_INTEGERS};

static int integer_word(size_t offset)
{
    size_t k;
    for (k = 0; k + 1 < sizeof STATE_INTEGERS / sizeof STATE_INTEGERS[0]; k += 2)
        if (STATE_INTEGERS[k] <= offset && offset < STATE_INTEGERS[k + 1]) return 1;
    return 0;
}

/* The FMU's own state after an OK step: every double of its model block (learned parameters,
 * rates, integrals, gains, the arm state, the delay line) finite, the block's size being in
 * the header at 40; and the serialized state accepted back by the FMU. */
static void state_finite(Inst c, const char *when)
{
    State s = NULL, back = NULL;
    size_t size = 0, i, n;
    unsigned char *buf;
    uint64_t model = 0;
    if (get_state(c, &s) != OK_) fail(when, "getFMUstate", NAN);
#if FUZZ_FMI == 2
    if (fmi2SerializedFMUstateSize(c, s, &size) != fmi2OK) fail(when, "size", NAN);
#else
    if (fmi3SerializedFMUStateSize(c, s, &size) != fmi3OK) fail(when, "size", NAN);
#endif
    buf = (unsigned char *)malloc(size);
    if (buf == NULL) abort();
#if FUZZ_FMI == 2
    if (fmi2SerializeFMUstate(c, s, (fmi2Byte *)buf, size) != fmi2OK) fail(when, "ser", NAN);
#else
    if (fmi3SerializeFMUState(c, s, buf, size) != fmi3OK) fail(when, "ser", NAN);
#endif
    memcpy(&model, buf + 40, 8);
    n = (size_t)model / 8;
    for (i = 0; i < n; i++) {
        double x;
        memcpy(&x, buf + size - (size_t)model + 8 * i, 8);
        if (!integer_word(8 * i) && !isfinite(x))
            fail(when, "model state double", (double)(8 * i));
    }
#if FUZZ_FMI == 2
    if (fmi2DeSerializeFMUstate(c, (const fmi2Byte *)buf, size, &back) != fmi2OK)
#else
    if (fmi3DeserializeFMUState(c, buf, size, &back) != fmi3OK)
#endif
        fail(when, "the FMU refuses its own state: deserialize", NAN);
    free_state(c, &back);
    free(buf);
    free_state(c, &s);
}

static int get_state(Inst c, State *s)
{
#if FUZZ_FMI == 2
    return fmi2GetFMUstate(c, s);
#else
    return fmi3GetFMUState(c, s);
#endif
}

static int set_state(Inst c, State s)
{
#if FUZZ_FMI == 2
    return fmi2SetFMUstate(c, s);
#else
    return fmi3SetFMUState(c, s);
#endif
}

static void free_state(Inst c, State *s)
{
#if FUZZ_FMI == 2
    fmi2FreeFMUstate(c, s);
#else
    fmi3FreeFMUState(c, s);
#endif
}

static int set_string(Inst c, unsigned int vr, uint8_t pick)
{
    static const char *const texts[4] = {"dp5", "rk4", "bogus", ""};
    const char *v = texts[pick & 3];
#if FUZZ_FMI == 2
    return fmi2SetString(c, &vr, 1, &v);
#else
    return fmi3SetString(c, &vr, 1, &v, 1);
#endif
}

/* Every variable through the getter of its type (and, for op bit 0x10, of a wrong type). */
static void get_all(Inst c, uint8_t op)
{
    int i;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const ModelVariable *v = &MODEL_VARIABLES[i];
        unsigned int vr = v->vr;
        double x;
        int type = (op & 0x10) ? (v->type + 1) % 4 : v->type;
#if FUZZ_FMI == 2
        fmi2Integer n;
        fmi2Boolean b;
        fmi2String str;
        if (type == MODEL_REAL) fmi2GetReal(c, &vr, 1, &x);
        else if (type == MODEL_INTEGER) fmi2GetInteger(c, &vr, 1, &n);
        else if (type == MODEL_BOOLEAN) fmi2GetBoolean(c, &vr, 1, &b);
        else fmi2GetString(c, &vr, 1, &str);
#else
        fmi3Int32 n;
        fmi3Boolean b;
        fmi3String str;
        if (type == MODEL_REAL) fmi3GetFloat64(c, &vr, 1, &x, 1);
        else if (type == MODEL_INTEGER) fmi3GetInt32(c, &vr, 1, &n, 1);
        else if (type == MODEL_BOOLEAN) fmi3GetBoolean(c, &vr, 1, &b, 1);
        else fmi3GetString(c, &vr, 1, &str, 1);
#endif
    }
}

/* Status queries, logging settings and the functions this FMU does not support. */
static void misc_calls(Inst c, uint8_t op)
{
    const char *cats[2] = {"logAll", (op & 0x20) ? "logBogus" : "logStatusError"};
#if FUZZ_FMI == 2
    fmi2Status st;
    fmi2Real r;
    fmi2Integer n;
    fmi2Boolean b;
    fmi2String str;
    const fmi2StatusKind kind = (fmi2StatusKind)((op >> 4) & 3);
    fmi2GetStatus(c, kind, &st);
    fmi2GetRealStatus(c, kind, &r);
    fmi2GetIntegerStatus(c, kind, &n);
    fmi2GetBooleanStatus(c, kind, &b);
    fmi2GetStringStatus(c, kind, &str);
    fmi2SetDebugLogging(c, (op & 0x40) != 0, (op >> 6) & 1 ? 2 : 0, cats);
    fmi2CancelStep(c);
    {
        unsigned int vr = 0;
        fmi2Integer order = 1;
        double x = 0.0;
        fmi2SetRealInputDerivatives(c, &vr, 1, &order, &x);
        fmi2GetRealOutputDerivatives(c, &vr, 1, &order, &x);
        fmi2GetDirectionalDerivative(c, &vr, 1, &vr, 1, &x, &x);
    }
#else
    size_t nd = 0;
    unsigned int vr = 0;
    int32_t order = 1;
    double x = 0.0;
    fmi3SetDebugLogging(c, (op & 0x40) != 0, (op >> 6) & 1 ? 2 : 0, cats);
    fmi3GetNumberOfVariableDependencies(c, vr, &nd);
    fmi3GetOutputDerivatives(c, &vr, 1, &order, &x, 1);
    fmi3GetDirectionalDerivative(c, &vr, 1, &vr, 1, &x, 1, &x, 1);
    fmi3GetNumberOfEventIndicators(c, &nd);
    fmi3GetNumberOfContinuousStates(c, &nd);
    fmi3EnterEventMode(c);
#endif
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 14695981039346656037ULL;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

/* serialize `s`, write a drawn value at a drawn 8-byte slot, re-sign, deserialize, set */
static void forge_state(Inst c, State s, Input *in, double *t, int *last_ok)
{
    size_t size = 0, slot;
    unsigned char *buf;
    State f = NULL;
    uint8_t a = 0, b = 0;
    double x;
    uint64_t h;
    int32_t failed = 0;
#if FUZZ_FMI == 2
    if (fmi2SerializedFMUstateSize(c, s, &size) != fmi2OK) return;
#else
    if (fmi3SerializedFMUStateSize(c, s, &size) != fmi3OK) return;
#endif
    buf = (unsigned char *)malloc(size);
    if (buf == NULL) return;
#if FUZZ_FMI == 2
    if (fmi2SerializeFMUstate(c, s, (fmi2Byte *)buf, size) != fmi2OK) goto done;
#else
    if (fmi3SerializeFMUState(c, s, buf, size) != fmi3OK) goto done;
#endif
    take(in, &a);
    take(in, &b);
    x = take_real(in);
    slot = 48 + 8 * ((((size_t)a << 8) | b) % ((size - 48) / 8));
    memcpy(buf + slot, &x, 8);
    h = fnv1a(buf + 48, size - 48);
    memcpy(buf + 32, &h, 8);
#if FUZZ_FMI == 2
    if (fmi2DeSerializeFMUstate(c, (const fmi2Byte *)buf, size, &f) != fmi2OK) goto done;
#else
    if (fmi3DeserializeFMUState(c, buf, size, &f) != fmi3OK) goto done;
#endif
    memcpy(&failed, buf + 52, sizeof failed); /* FmuGlueState.failed, after the header */
    if (set_state(c, f) == OK_) {
        /* accepted: a state of this FMU, so it must be healthy (after a latched failure the
         * outputs are undefined, as after a Discard) */
        if (!failed) outputs_finite(c, "an accepted forged state has a non-finite output");
        *last_ok = 0;
        if (do_step(c, *t, 1e-3) == OK_) {
            *last_ok = 1;
            outputs_finite(c, "a step from an accepted forged state is not healthy");
            state_finite(c, "a step from an accepted forged state is not healthy");
            *t += 1e-3;
        }
    }
    free_state(c, &f);
done:
    free(buf);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    Input in = {data, size};
    Inst c = make();
    State s = NULL;
    double t = 0.0, x;
    uint8_t op, b;
    int ops = 0, running = 0, st, last_ok = 0;
    if (c == NULL) fail("instantiate failed", "token", 0);
    /* parameters before initialization */
    while (take(&in, &op) && op != 0xFF && ops++ < FUZZ_MAX_OPS) {
        const ModelVariable *v;
        if (!take(&in, &b)) break;
        v = &MODEL_VARIABLES[b % MODEL_N_VARIABLES];
        if (v->causality != MODEL_PARAMETER) continue;
        if (v->type == MODEL_REAL) set_real(c, v->vr, take_real(&in));
        else if (v->type == MODEL_INTEGER) set_int(c, v->vr, op);
        else if (v->type == MODEL_BOOLEAN) set_bool(c, v->vr, op & 1);
        else set_string(c, v->vr, op);
    }
    running = init(c, 0.0) == 0;
    while (running && take(&in, &op) && ops++ < FUZZ_MAX_OPS) {
        switch (op % 10) {
        case 8:
            get_all(c, op);
            break;
        case 9:
            misc_calls(c, op);
            break;
        case 0:
        case 1: { /* an input */
            const ModelVariable *v;
            if (!take(&in, &b)) break;
            v = &MODEL_VARIABLES[b % MODEL_N_VARIABLES];
            x = take_real(&in);
            if (v->type == MODEL_REAL) set_real(c, v->vr, x);
            break;
        }
        case 2:
        case 3: { /* a step: usually on the grid, sometimes a drawn t and h */
            double tt = t, h = 1e-3;
            if (op & 0x10) h = take_real(&in);
            if (op & 0x20) tt = take_real(&in);
            st = do_step(c, tt, h);
            if (st == OK_) {
                outputs_finite(c, "an OK step left a non-finite output");
                if (op & 0x40) state_finite(c, "an OK step left an unhealthy state");
                last_ok = 1;
                t = tt + h;
            }
            if (st != OK_) last_ok = 0;
            if (st > 2) running = 0;
            break;
        }
        case 4: /* take a state */
            get_state(c, &s);
            break;
        case 5: /* restore it */
            if (s != NULL && set_state(c, s) == OK_)
                last_ok = 0; /* the restored state's last step may have been refused (the
                              * outputs of a failed one are undefined): judged at the next
                              * OK step */
            break;
        case 6: /* forge it */
            if (s != NULL) forge_state(c, s, &in, &t, &last_ok);
            break;
        case 7: /* reset and initialize again, or terminate */
            if (op & 0x40) {
#if FUZZ_FMI == 2
                fmi2Terminate(c);
#else
                fmi3Terminate(c);
#endif
                running = 0;
            } else {
#if FUZZ_FMI == 2
                fmi2Reset(c);
#else
                fmi3Reset(c);
#endif
                t = 0.0;
                last_ok = 0;
                running = init(c, 0.0) == 0;
            }
            break;
        }
    }
    if (running && last_ok) state_finite(c, "the last OK step left an unhealthy state");
    if (s != NULL) free_state(c, &s);
#if FUZZ_FMI == 2
    fmi2FreeInstance(c);
#else
    fmi3FreeInstance(c);
#endif
    return 0;
}
