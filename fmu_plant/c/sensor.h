/* sensor.h - the sensor of the arm's measurement in C, mirroring fmu_plant/sensor.py function by
 * function: the checks of SensorParams, Sensor.reset and Sensor.measure (noise, quantisation,
 * delay per channel q[1], q[2], dq[1], dq[2]). The noise of channel c is numpy's
 * Generator(PCG64(SeedSequence([seed, c]))).standard_normal() bit for bit (sensor_noise.c), so
 * both kinds of the Sensor FMU measure the same values. Plain data, no allocation, no pointers
 * (a Sensor is copied with memcpy for FMU states). */
#ifndef FMU_PLANT_SENSOR_H
#define FMU_PLANT_SENSOR_H

#include <stdint.h>

#include "sensor_noise.h"

#define SENSOR_N_CHANNELS 4
#define SENSOR_MAX_DELAY 10000 /* fmu_plant.sensor._MAX_DELAY */

/* SensorParams. */
typedef struct {
    double noise_std[SENSOR_N_CHANNELS];
    double quantum[SENSOR_N_CHANNELS];
    int64_t delay; /* whole samples, 0..SENSOR_MAX_DELAY */
    int64_t seed;  /* 0..2**63 - 1 */
} SensorParams;

/* Sensor: the parameters, one generator per channel, the sample count and the delay line (a
 * ring of `delay` measurements; head: the oldest, read and overwritten by the next one). */
typedef struct {
    SensorParams p;
    SensorNoise noise[SENSOR_N_CHANNELS];
    uint64_t samples;
    int64_t head;
    double line[SENSOR_MAX_DELAY][SENSOR_N_CHANNELS];
} Sensor;

/* What SensorParams.__post_init__ refuses first (the model file words the message). */
typedef enum {
    SENSOR_VALID = 0,
    SENSOR_BAD_NOISE_STD, /* a noise_std not finite or < 0 */
    SENSOR_BAD_QUANTUM,   /* a quantum not finite or < 0 */
    SENSOR_BAD_DELAY,     /* delay outside [0, SENSOR_MAX_DELAY] */
    SENSOR_BAD_SEED       /* seed < 0 */
} SensorCheck;

/* SensorParams.__post_init__, its checks in its order. */
SensorCheck sensor_params_check(const SensorParams *p);

/* Sensor.reset: the generators as seeded, an empty delay line, no samples. */
void sensor_reset(Sensor *s, const SensorParams *p);

/* Sensor.measure: the measurement read at this period from the true state x into y; 0, or
 * c + 1 when channel c's quantisation overflows (y[c] then holds the value it divided), or
 * -(c + 1) when channel c's measurement is not finite (y[c] then holds it; x must be finite:
 * the caller checks). */
int sensor_measure(Sensor *s, const double x[SENSOR_N_CHANNELS], double y[SENSOR_N_CHANNELS]);

#endif /* FMU_PLANT_SENSOR_H */
