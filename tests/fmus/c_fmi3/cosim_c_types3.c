/* FMI 3.0 Co-Simulation test FMU of the master's tests: every FMI 3.0 type the master
 * exchanges or sets (Float64, Int32, Boolean, String, a Float64 array parameter).
 *
 *   y      = (gains[0] + gains[1] + gains[2]) * u + n + flag   (discrete, from u at t_k)
 *   count  = number of steps done; on = flag xor (count odd)
 *   echo_b = b_in, echo_i = i_in (the inputs at t_k); label_len = strlen(label)
 *   from t >= t_fail: doStep returns Discard (logged); from t >= t_end_sim: terminateSimulation
 *
 * Only the functions the master calls do something; fmpy binds every FMI 3.0 function, the
 * rest are added by the test build as stubs returning fmi3Error. */
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define EXPORT __attribute__((visibility("default")))

typedef struct {
    double u, y, gains[3], t_fail, t_end_sim;
    int n, count, i_in, echo_i, label_len;
    bool flag, on, b_in, echo_b;
    char label[256];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Inst;

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd)
{
    (void)name; (void)resources; (void)visible; (void)loggingOn; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)req; (void)nreq; (void)upd;
    if (token == NULL || strcmp(token, "{6f1c3f5e-2b9a-4c1e-9d33-cosim-types3}") != 0)
        return NULL;
    Inst *s = calloc(1, sizeof(Inst));
    if (s == NULL) return NULL;
    s->gains[0] = 1.0; s->gains[1] = 2.0; s->gains[2] = 3.0;
    s->t_fail = 1e300; s->t_end_sim = 1e300;
    strcpy(s->label, "a");
    s->label_len = 1;
    s->env = env;
    s->log = log;
    return s;
}

EXPORT void fmi3FreeInstance(fmi3Instance i) { free(i); }
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean tolDefined,
                                              fmi3Float64 tol, fmi3Float64 start,
                                              fmi3Boolean stopDefined, fmi3Float64 stop)
{
    (void)i; (void)tolDefined; (void)tol; (void)start; (void)stopDefined; (void)stop;
    return fmi3OK;
}
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance i)
{
    Inst *s = i;
    s->label_len = (int)strlen(s->label);
    s->on = s->flag;
    return fmi3OK;
}
EXPORT fmi3Status fmi3Terminate(fmi3Instance i) { (void)i; return fmi3OK; }

static double *real_ref(Inst *s, fmi3ValueReference vr, size_t *n)
{
    *n = 1;
    switch (vr) {
    case 1: return &s->u;
    case 2: return &s->y;
    case 3: *n = 3; return s->gains;
    case 14: return &s->t_fail;
    case 15: return &s->t_end_sim;
    default: return NULL;
    }
}

static int *int_ref(Inst *s, fmi3ValueReference vr)
{
    switch (vr) {
    case 4: return &s->n;
    case 7: return &s->count;
    case 10: return &s->i_in;
    case 12: return &s->echo_i;
    case 13: return &s->label_len;
    default: return NULL;
    }
}

static bool *bool_ref(Inst *s, fmi3ValueReference vr)
{
    switch (vr) {
    case 5: return &s->flag;
    case 8: return &s->on;
    case 9: return &s->b_in;
    case 11: return &s->echo_b;
    default: return NULL;
    }
}

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float64 v[], size_t nv)
{
    size_t k = 0;
    for (size_t j = 0; j < nvr; j++) {
        size_t n;
        double *p = real_ref(i, vr[j], &n);
        if (p == NULL || k + n > nv) return fmi3Error;
        for (size_t m = 0; m < n; m++) v[k++] = p[m];
    }
    return k == nv ? fmi3OK : fmi3Error;
}
EXPORT fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 v[], size_t nv)
{
    size_t k = 0;
    for (size_t j = 0; j < nvr; j++) {
        size_t n;
        double *p = real_ref(i, vr[j], &n);
        if (p == NULL || k + n > nv) return fmi3Error;
        for (size_t m = 0; m < n; m++) p[m] = v[k++];
    }
    return k == nv ? fmi3OK : fmi3Error;
}
EXPORT fmi3Status fmi3GetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Int32 v[], size_t nv)
{
    if (nv != nvr) return fmi3Error;
    for (size_t j = 0; j < nvr; j++) {
        int *p = int_ref(i, vr[j]);
        if (p == NULL) return fmi3Error;
        v[j] = *p;
    }
    return fmi3OK;
}
EXPORT fmi3Status fmi3SetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Int32 v[], size_t nv)
{
    if (nv != nvr) return fmi3Error;
    for (size_t j = 0; j < nvr; j++) {
        int *p = int_ref(i, vr[j]);
        if (p == NULL) return fmi3Error;
        *p = v[j];
    }
    return fmi3OK;
}
EXPORT fmi3Status fmi3GetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Boolean v[], size_t nv)
{
    if (nv != nvr) return fmi3Error;
    for (size_t j = 0; j < nvr; j++) {
        bool *p = bool_ref(i, vr[j]);
        if (p == NULL) return fmi3Error;
        v[j] = *p;
    }
    return fmi3OK;
}
EXPORT fmi3Status fmi3SetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Boolean v[], size_t nv)
{
    if (nv != nvr) return fmi3Error;
    for (size_t j = 0; j < nvr; j++) {
        bool *p = bool_ref(i, vr[j]);
        if (p == NULL) return fmi3Error;
        *p = v[j];
    }
    return fmi3OK;
}
EXPORT fmi3Status fmi3GetString(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                fmi3String v[], size_t nv)
{
    Inst *s = i;
    if (nvr != 1 || nv != 1 || vr[0] != 6) return fmi3Error;
    v[0] = s->label;
    return fmi3OK;
}
EXPORT fmi3Status fmi3SetString(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3String v[], size_t nv)
{
    Inst *s = i;
    if (nvr != 1 || nv != 1 || vr[0] != 6 || v[0] == NULL || strlen(v[0]) >= sizeof s->label)
        return fmi3Error;
    strcpy(s->label, v[0]);
    return fmi3OK;
}

EXPORT fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
                             fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                             fmi3Float64 *last)
{
    Inst *s = i;
    (void)noSet;
    *event = false;
    *early = false;
    *terminate = false;
    *last = t;
    if (t >= s->t_fail - 1e-12) {
        if (s->log) s->log(s->env, fmi3Discard, "logStatusDiscard", "step rejected (t_fail)");
        return fmi3Discard;
    }
    if (t >= s->t_end_sim - 1e-12) {
        *terminate = true;
        return fmi3OK;
    }
    s->y = (s->gains[0] + s->gains[1] + s->gains[2]) * s->u + s->n + (s->flag ? 1 : 0);
    s->echo_b = s->b_in;
    s->echo_i = s->i_in;
    s->count += 1;
    s->on = s->flag != (s->count % 2 == 1);
    *last = t + h;
    return fmi3OK;
}
