/* reference_model.c - the Reference FMU's model file (model.h): mirrors the Reference slave of
 * fmu_plant/fmu_slaves.py over reference.c. The outputs are published at the start time at
 * initialization (and before it, whenever the parameters allow) and at the end of each step,
 * t_(k+1) = t0 + (k + 1) h0 on the host's grid (the master's own point, as the slave's
 * _end_time does). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "reference.h"

#define REF_P R_amplitude_LEN

typedef struct {
    double t0;
    double h0; /* the first step size (0: none yet) */
    double amplitude[REF_P], omega[REF_P], phase[REF_P], offset[REF_P];
} ReferenceData;

static const char *const PARAM_NAMES[4] = {"amplitude", "omega", "phase", "offset"};

size_t model_data_size(void) { return sizeof(ReferenceData); }

static void publish(const ReferenceData *d, ModelValues *v, double t)
{
    double out[3 * REF_P];
    int i;
    reference_values(REF_P, d->amplitude, d->omega, d->phase, d->offset, t, out);
    for (i = 0; i < REF_P; i++) {
        v->real[R_q_ref + i] = out[i];
        v->real[R_dq_ref + i] = out[REF_P + i];
        v->real[R_ddq_ref + i] = out[2 * REF_P + i];
    }
}

ModelStatus model_initialize(void *data, ModelValues *values, double start_time,
                             const ModelLogger *logger)
{
    ReferenceData *d = (ReferenceData *)data;
    const int first[4] = {R_amplitude, R_omega, R_phase, R_offset};
    double *dest[4];
    int j, i;
    dest[0] = d->amplitude;
    dest[1] = d->omega;
    dest[2] = d->phase;
    dest[3] = d->offset;
    for (j = 0; j < 4; j++)
        for (i = 0; i < REF_P; i++) {
            const double v = values->real[first[j] + i];
            if (!isfinite(v)) {
                model_log(logger, MODEL_ERROR, "initialization failed: parameter %s[%d] = %s "
                          "is not finite", PARAM_NAMES[j], i + 1,
                          isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf"));
                return MODEL_ERROR;
            }
            dest[j][i] = v;
        }
    d->t0 = start_time;
    d->h0 = 0.0;
    publish(d, values, start_time);
    return MODEL_OK;
}

ModelStatus model_do_step(void *data, ModelValues *values, double t, double h, double host_h,
                          const ModelLogger *logger)
{
    ReferenceData *d = (ReferenceData *)data;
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
    const ReferenceData *d = (const ReferenceData *)data;
    ReferenceData fresh;
    if (!initialized)
        return model_state_block_zero(data, sizeof(ReferenceData), "a reference", logger);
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
