/* sensor_model.c - the Sensor FMU's model file (model.h): mirrors the SensorStepper of
 * fmu_plant/stepper.py over sensor.c (the parameter checks in the same order with the same
 * messages; the inputs as the host set them measured at initialization, then once per
 * communication step). */
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "sensor.h"

typedef struct {
    Sensor s;
    double y[SENSOR_N_CHANNELS]; /* the published measurement */
} SensorData;

static const int X_INDEX[SENSOR_N_CHANNELS] = {R_q_1, R_q_2, R_dq_1, R_dq_2};
static const int Y_INDEX[SENSOR_N_CHANNELS] = {R_q_meas_1, R_q_meas_2, R_dq_meas_1,
                                               R_dq_meas_2};
static const int NOISE_INDEX[SENSOR_N_CHANNELS] = {R_noise_q_1, R_noise_q_2, R_noise_dq_1,
                                                   R_noise_dq_2};
static const int QUANTUM_INDEX[SENSOR_N_CHANNELS] = {R_quantum_q_1, R_quantum_q_2,
                                                     R_quantum_dq_1, R_quantum_dq_2};
static const char *const X_NAMES[SENSOR_N_CHANNELS] = {"q[1]", "q[2]", "dq[1]", "dq[2]"};
static const char *const Y_NAMES[SENSOR_N_CHANNELS] = {"q_meas[1]", "q_meas[2]", "dq_meas[1]",
                                                       "dq_meas[2]"};
#define CHANNELS_REPR "('q[1]', 'q[2]', 'dq[1]', 'dq[2]')" /* SENSOR_CHANNELS as Python prints */

size_t model_data_size(void) { return sizeof(SensorData); }

static void read_params(const ModelValues *v, SensorParams *p)
{
    int c;
    for (c = 0; c < SENSOR_N_CHANNELS; c++) {
        p->noise_std[c] = v->real[NOISE_INDEX[c]];
        p->quantum[c] = v->real[QUANTUM_INDEX[c]];
    }
    p->delay = v->integer[I_delay];
    p->seed = v->integer[I_seed];
}

/* The tuple of four reals as Python's repr writes it: "(0.0, -1.0, 0.0, 0.0)". */
static void format_four(char *buf, size_t size, const double v[SENSOR_N_CHANNELS])
{
    char text[4][32];
    int c;
    for (c = 0; c < SENSOR_N_CHANNELS; c++) model_format_real(text[c], sizeof text[c], v[c]);
    snprintf(buf, size, "(%s, %s, %s, %s)", text[0], text[1], text[2], text[3]);
}

/* SensorStepper._params: MODEL_ERROR with SensorParams' message when p is refused. */
static ModelStatus check_params(const SensorParams *p, const char *prefix,
                                const ModelLogger *logger)
{
    const SensorCheck check = sensor_params_check(p);
    char four[160];
    switch (check) {
    case SENSOR_VALID:
        return MODEL_OK;
    case SENSOR_BAD_NOISE_STD:
    case SENSOR_BAD_QUANTUM: {
        const int noise = check == SENSOR_BAD_NOISE_STD;
        format_four(four, sizeof four, noise ? p->noise_std : p->quantum);
        model_log(logger, MODEL_ERROR, "%s: parameter out of range: %s: expected 4 finite "
                  "numbers >= 0 (one per channel " CHANNELS_REPR "), got %s", prefix,
                  noise ? "noise_std" : "quantum", four);
        return MODEL_ERROR;
    }
    case SENSOR_BAD_DELAY:
        model_log(logger, MODEL_ERROR, "%s: parameter out of range: delay: expected an "
                  "integer in [0, %d], got %lld", prefix, SENSOR_MAX_DELAY, (long long)p->delay);
        return MODEL_ERROR;
    case SENSOR_BAD_SEED:
    default:
        model_log(logger, MODEL_ERROR, "%s: parameter out of range: seed: expected an integer "
                  "in [0, 9223372036854775807], got %lld", prefix, (long long)p->seed);
        return MODEL_ERROR;
    }
}

/* What a failure of measure() is prefixed with: at initialization, or at step time t (formatted
 * only when a failure is logged: the step itself formats nothing). */
static void failure_prefix(char *buf, size_t size, int step, double t)
{
    char text[32];
    if (!step) {
        snprintf(buf, size, "initialization failed");
        return;
    }
    model_format_real(text, sizeof text, t);
    snprintf(buf, size, "t = %s", text);
}

/* SensorStepper._measure: the inputs checked finite, measured, the outputs published; a
 * failure is MODEL_ERROR at initialization (step 0), MODEL_DISCARD in a step at t. */
static ModelStatus measure(SensorData *d, ModelValues *values, int step, double t,
                           const ModelLogger *logger)
{
    const ModelStatus failure = step ? MODEL_DISCARD : MODEL_ERROR;
    double x[SENSOR_N_CHANNELS], y[SENSOR_N_CHANNELS];
    char prefix[48], a[32], b[32];
    int c;
    for (c = 0; c < SENSOR_N_CHANNELS; c++) {
        x[c] = values->real[X_INDEX[c]];
        if (!isfinite(x[c])) {
            failure_prefix(prefix, sizeof prefix, step, t);
            model_format_real(a, sizeof a, x[c]);
            model_log(logger, failure, "%s: input %s = %s is not finite", prefix, X_NAMES[c],
                      a);
            return failure;
        }
    }
    c = sensor_measure(&d->s, x, y);
    if (c < 0) {
        char std[32], quantum[32];
        c = -c - 1;
        failure_prefix(prefix, sizeof prefix, step, t);
        model_format_real(a, sizeof a, x[c]);
        model_format_real(std, sizeof std, d->s.p.noise_std[c]);
        model_format_real(quantum, sizeof quantum, d->s.p.quantum[c]);
        model_format_real(b, sizeof b, y[c]);
        model_log(logger, failure, "%s: measurement of %s overflows: %s with noise_std %s and "
                  "quantum %s gives %s", prefix, X_NAMES[c], a, std, quantum, b);
        return failure;
    }
    if (c) {
        failure_prefix(prefix, sizeof prefix, step, t);
        model_format_real(a, sizeof a, y[c - 1]);
        model_format_real(b, sizeof b, d->s.p.quantum[c - 1]);
        model_log(logger, failure, "%s: quantisation of %s overflows: %s / quantum %s is not "
                  "finite", prefix, X_NAMES[c - 1], a, b);
        return failure;
    }
    for (c = 0; c < SENSOR_N_CHANNELS; c++) values->real[Y_INDEX[c]] = d->y[c] = y[c];
    return MODEL_OK;
}

ModelStatus model_initialize(void *data, ModelValues *values, double start_time,
                             const ModelLogger *logger)
{
    SensorData *d = (SensorData *)data;
    SensorParams p;
    memset(&p, 0, sizeof p);
    read_params(values, &p);
    if (check_params(&p, "initialization failed", logger) != MODEL_OK) return MODEL_ERROR;
    sensor_reset(&d->s, &p);
    return measure(d, values, 0, start_time, logger);
}

ModelStatus model_do_step(void *data, ModelValues *values, double t, double h, double host_h,
                          const ModelLogger *logger)
{
    (void)h;
    (void)host_h;
    return measure((SensorData *)data, values, 1, t, logger);
}

/* model.h: the sensor's part of a state. Its parameters are those of the state's values
 * (which pass their checks), each generator's increment the one its seed and channel give
 * (the state of a PCG64 is any 128-bit number), the delay line's head inside the line, the
 * line finite where used and zero beyond, the published measurement finite and the outputs. */
ModelStatus model_validate_state(const void *data, const ModelValues *values, int initialized,
                                 const ModelLogger *logger)
{
    const SensorData *d = (const SensorData *)data;
    SensorParams p;
    SensorNoise fresh;
    int64_t k;
    uint32_t c;
    if (!initialized) return model_state_block_zero(data, sizeof(SensorData), "a sensor", logger);
    memset(&p, 0, sizeof p);
    read_params(values, &p);
    if (check_params(&p, "state refused", logger) != MODEL_OK) return MODEL_ERROR;
    if (memcmp(&p, &d->s.p, sizeof p) != 0) {
        model_log(logger, MODEL_ERROR, "state refused: the sensor's settings are not those of "
                  "its parameters");
        return MODEL_ERROR;
    }
    for (c = 0; c < SENSOR_N_CHANNELS; c++) {
        sensor_noise_seed(&fresh, (uint64_t)p.seed, c);
        if (d->s.noise[c].inc_hi != fresh.inc_hi || d->s.noise[c].inc_lo != fresh.inc_lo) {
            model_log(logger, MODEL_ERROR, "state refused: the noise generator of %s is not "
                      "one its seed %lld starts", X_NAMES[c], (long long)p.seed);
            return MODEL_ERROR;
        }
    }
    if (d->s.samples == 0 || d->s.head < 0 || d->s.head >= (p.delay > 0 ? p.delay : 1)) {
        model_log(logger, MODEL_ERROR, "state refused: the sensor's sample count %llu or "
                  "delay-line head %lld is out of range", (unsigned long long)d->s.samples,
                  (long long)d->s.head);
        return MODEL_ERROR;
    }
    for (k = 0; k < SENSOR_MAX_DELAY; k++)
        for (c = 0; c < SENSOR_N_CHANNELS; c++)
            if (k < p.delay ? !isfinite(d->s.line[k][c]) : d->s.line[k][c] != 0.0) {
                model_log(logger, MODEL_ERROR, "state refused: the sensor's delay line holds "
                          "a value it cannot hold at sample %lld of %s", (long long)k,
                          X_NAMES[c]);
                return MODEL_ERROR;
            }
    for (c = 0; c < SENSOR_N_CHANNELS; c++)
        if (!isfinite(d->y[c]) || !(values->real[Y_INDEX[c]] == d->y[c])) {
            model_log(logger, MODEL_ERROR, "state refused: the output %s is not the sensor's "
                      "measurement", Y_NAMES[c]);
            return MODEL_ERROR;
        }
    return MODEL_OK;
}
