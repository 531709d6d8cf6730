/* signal_reference_model.c - the model file (fmu_export/c/model.h) of a TOML controller's
 * reference FMU <Name>Reference: mirrors GenericReference of fmu_plant/fmu_slaves.py over
 * signal_reference.c. The structure (p channels, derivatives up to n, S sinusoids and Q steps
 * per channel, the output indices) comes from signal_reference_config.h, rendered by
 * fmu_export/native_build.py from the TOML; the values are the FMI parameters offset[i],
 * amplitude[i,m], omega[i,m], phase[i,m], step_height[i,q], step_time[i,q], step_rise[i,q].
 * Outputs are published at the start time at initialization (and before it, whenever the
 * parameters allow) and at the end of each step on the host's grid (GenericReference._step:
 * grid_time(t + h)). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "signal_reference.h"
#include "signal_reference_config.h"

#define SIG_STRIDE (SIG_N + 2)
#define SIG_NS (SIG_P * SIG_SINES + 1) /* +1: no empty array */
#define SIG_NQ (SIG_P * SIG_STEPS + 1)

typedef struct {
    double t0;
    double h0; /* the first step size (0: none yet) */
    double offset[SIG_P];
    double amplitude[SIG_NS], omega[SIG_NS], phase[SIG_NS];
    double height[SIG_NQ], time[SIG_NQ], rise[SIG_NQ];
    double polys[(SIG_N + 1) * SIG_STRIDE];
} SignalData;

static const int OUT_INDEX[(SIG_N + 1) * SIG_P] = SIG_OUT_INDEX;

size_t model_data_size(void) { return sizeof(SignalData); }

/* the one formatter of reals in messages (model_common.c) */
#define format_real model_format_real

/* check_finite("parameter NAME", value) of GenericReference._make for one table (cols per
 * channel; cols < 0: the vector offset[i]). */
static int read_table(const ModelValues *v, int first, const char *name, int cols, double *dest,
                      const ModelLogger *logger)
{
    const int count = cols < 0 ? SIG_P : SIG_P * cols;
    char text[40];
    int e;
    for (e = 0; e < count; ++e) {
        const double x = v->real[first + e];
        if (!isfinite(x)) {
            format_real(text, sizeof text, x);
            if (cols < 0)
                model_log(logger, MODEL_ERROR, "initialization failed: parameter %s[%d] = %s "
                          "is not finite", name, e + 1, text);
            else
                model_log(logger, MODEL_ERROR, "initialization failed: parameter %s[%d,%d] = "
                          "%s is not finite", name, e / cols + 1, e % cols + 1, text);
            return 1;
        }
        dest[e] = x;
    }
    return 0;
}

/* SignalReference's check of step_rise (> 0), its message with the table as Python writes a
 * tuple of tuples. */
static int check_rise(const SignalData *d, const ModelLogger *logger)
{
#if SIG_STEPS > 0
    char text[40], table[768];
    size_t used = 0;
    int bad = 0, i, j;
    for (i = 0; i < SIG_P * SIG_STEPS; ++i)
        bad = bad || !(d->rise[i] > 0.0);
    if (!bad)
        return 0;
    table[0] = '\0';
    for (i = 0; i < SIG_P && used + 1 < sizeof table; ++i) {
        used += (size_t)snprintf(table + used, sizeof table - used, "(");
        for (j = 0; j < SIG_STEPS && used + 1 < sizeof table; ++j) {
            format_real(text, sizeof text, d->rise[i * SIG_STEPS + j]);
            used += (size_t)snprintf(table + used, sizeof table - used, "%s%s",
                                     j ? ", " : "", text);
        }
        if (used + 1 < sizeof table)
            used += (size_t)snprintf(table + used, sizeof table - used, "%s)%s",
                                     SIG_STEPS == 1 ? "," : "", i + 1 < SIG_P ? ", " : "");
    }
    model_log(logger, MODEL_ERROR, "initialization failed: parameters rejected: step_rise: "
              "expected values > 0, got (%s%s)", table, SIG_P == 1 ? "," : "");
    return 1;
#else
    (void)d;
    (void)logger;
    return 0;
#endif
}

static void publish(const SignalData *d, ModelValues *v, double t)
{
    double out[(SIG_N + 1) * SIG_P];
    int i;
    signal_reference_values(SIG_P, SIG_N, SIG_SINES, SIG_STEPS, d->offset, d->amplitude,
                            d->omega, d->phase, d->height, d->time, d->rise, d->polys,
                            SIG_STRIDE, t, out);
    for (i = 0; i < (SIG_N + 1) * SIG_P; ++i)
        v->real[OUT_INDEX[i]] = out[i];
}

/* GenericReference._initialize (= _initial_outputs): the reference from the parameters,
 * published at the start time. */
ModelStatus model_initialize(void *data, ModelValues *values, double start_time,
                             const ModelLogger *logger)
{
    SignalData *d = (SignalData *)data;
    if (read_table(values, R_offset, "offset", -1, d->offset, logger))
        return MODEL_ERROR;
#if SIG_SINES > 0
    if (read_table(values, R_amplitude, "amplitude", SIG_SINES, d->amplitude, logger) ||
        read_table(values, R_omega, "omega", SIG_SINES, d->omega, logger) ||
        read_table(values, R_phase, "phase", SIG_SINES, d->phase, logger))
        return MODEL_ERROR;
#endif
#if SIG_STEPS > 0
    if (read_table(values, R_step_height, "step_height", SIG_STEPS, d->height, logger) ||
        read_table(values, R_step_time, "step_time", SIG_STEPS, d->time, logger) ||
        read_table(values, R_step_rise, "step_rise", SIG_STEPS, d->rise, logger))
        return MODEL_ERROR;
#endif
    if (check_rise(d, logger))
        return MODEL_ERROR;
    signal_step_polynomials(SIG_N, SIG_STRIDE, d->polys);
    d->t0 = start_time;
    d->h0 = 0.0;
    publish(d, values, start_time);
    return MODEL_OK;
}

/* GenericReference._step: x_d at the end of the step, t + h as the grid point it stands for
 * (FmiAdapter.grid_time; the glue's ts + hs can be an ulp off t0 + (k + 1) h0). */
ModelStatus model_do_step(void *data, ModelValues *values, double t, double h, double host_h,
                          const ModelLogger *logger)
{
    SignalData *d = (SignalData *)data;
    (void)logger;
    (void)host_h;
    if (!(d->h0 > 0.0)) d->h0 = h;
    publish(d, values, model_grid_time(t + h, d->t0, d->h0));
    return MODEL_OK;
}

/* model.h: the reference's part of a state: its tables bit for bit those model_initialize
 * builds from the state's parameters (which pass its checks), the grid origin and the first
 * step size finite (the step size >= 0); the outputs are checked finite by the glue. */
ModelStatus model_validate_state(const void *data, const ModelValues *values, int initialized,
                                 const ModelLogger *logger)
{
    const SignalData *d = (const SignalData *)data;
    SignalData fresh;
    if (!initialized)
        return model_state_block_zero(data, sizeof(SignalData), "a reference", logger);
    if (!isfinite(d->t0) || !(isfinite(d->h0) && d->h0 >= 0.0)) {
        char a[32], b[32];
        model_format_real(a, sizeof a, d->t0);
        model_format_real(b, sizeof b, d->h0);
        model_log(logger, MODEL_ERROR, "state refused: the reference's start time %s or "
                  "first step size %s is not finite (or < 0)", a, b);
        return MODEL_ERROR;
    }
    if (model_state_rebuild(&fresh, sizeof fresh, values, d->t0, logger) != MODEL_OK)
        return MODEL_ERROR;
    fresh.h0 = d->h0;
    if (memcmp(&fresh, d, sizeof fresh) != 0) {
        model_log(logger, MODEL_ERROR, "state refused: the reference's tables are not those "
                  "its parameters build");
        return MODEL_ERROR;
    }
    return MODEL_OK;
}
