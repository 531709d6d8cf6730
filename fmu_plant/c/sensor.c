/* sensor.c - Sensor of fmu_plant/sensor.py in C (see sensor.h). */
#include "sensor.h"

#include <math.h>
#include <string.h>

static int all_finite_nonnegative(const double v[SENSOR_N_CHANNELS])
{
    int c;
    for (c = 0; c < SENSOR_N_CHANNELS; c++)
        if (!(isfinite(v[c]) && v[c] >= 0.0)) return 0;
    return 1;
}

SensorCheck sensor_params_check(const SensorParams *p)
{
    if (!all_finite_nonnegative(p->noise_std)) return SENSOR_BAD_NOISE_STD;
    if (!all_finite_nonnegative(p->quantum)) return SENSOR_BAD_QUANTUM;
    if (p->delay < 0 || p->delay > SENSOR_MAX_DELAY) return SENSOR_BAD_DELAY;
    if (p->seed < 0) return SENSOR_BAD_SEED;
    return SENSOR_VALID;
}

void sensor_reset(Sensor *s, const SensorParams *p)
{
    uint32_t c;
    memset(s, 0, sizeof *s);
    s->p = *p;
    for (c = 0; c < SENSOR_N_CHANNELS; c++)
        sensor_noise_seed(&s->noise[c], (uint64_t)p->seed, c);
}

int sensor_measure(Sensor *s, const double x[SENSOR_N_CHANNELS], double y[SENSOR_N_CHANNELS])
{
    const SensorParams *p = &s->p;
    double *slot;
    int64_t k;
    int c;
    for (c = 0; c < SENSOR_N_CHANNELS; c++) {
        double v = x[c];
        if (p->noise_std[c] > 0.0) v += p->noise_std[c] * sensor_noise_normal(&s->noise[c]);
        if (p->quantum[c] > 0.0) {
            const double r = v / p->quantum[c];
            if (!isfinite(r)) {
                y[c] = v;
                return c + 1;
            }
            /* Python's round(r) is an int, so no -0.0: adding +0.0 turns -0.0 into 0.0 */
            v = p->quantum[c] * (nearbyint(r) + 0.0);
        }
        if (!isfinite(v)) {
            y[c] = v;
            return -(c + 1);
        }
        y[c] = v;
    }
    s->samples++;
    if (p->delay == 0) return 0;
    if (s->samples == 1) /* the sensor at rest before t_0: the line holds the first sample */
        for (k = 0; k < p->delay; k++) memcpy(s->line[k], y, sizeof s->line[k]);
    slot = s->line[s->head];
    for (c = 0; c < SENSOR_N_CHANNELS; c++) {
        const double oldest = slot[c];
        slot[c] = y[c];
        y[c] = oldest;
    }
    s->head = (s->head + 1) % p->delay;
    return 0;
}
