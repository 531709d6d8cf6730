/* sensor_noise.h - the Sensor's Gaussian noise in portable C99, bit for bit numpy's: channel c of
 * seed s draws numpy.random.Generator(PCG64(SeedSequence([s, c]))).standard_normal(), one
 * sample per call (fmu_plant/sensor.py). */
#ifndef FMU_PLANT_SENSOR_NOISE_H
#define FMU_PLANT_SENSOR_NOISE_H

#include <stdint.h>

/* PCG64 (numpy.random.PCG64): 128-bit state and increment as 64-bit halves (no __int128: the
 * sources must also compile with MSVC). Plain data: copying the struct copies the generator. */
typedef struct { uint64_t state_hi, state_lo, inc_hi, inc_lo; } SensorNoise;

/* The generator numpy.random.PCG64(numpy.random.SeedSequence([seed, channel])) starts in. */
void sensor_noise_seed(SensorNoise *g, uint64_t seed, uint32_t channel);

/* The next numpy.random.Generator(PCG64).standard_normal() of g (numpy's 256-box ziggurat). */
double sensor_noise_normal(SensorNoise *g);

#endif /* FMU_PLANT_SENSOR_NOISE_H */
