/* sensor_noise_dump.c - N normals of the native Sensor's noise (fmu_plant/c/sensor_noise.c) for
 * (seed, channel), written as raw doubles to a file, for the win64 comparison with numpy
 * (tests/test_native_hosts.py). Usage: sensor_noise_dump SEED CHANNEL N FILE */
#include <stdio.h>
#include <stdlib.h>

#include "sensor_noise.h"

int main(int argc, char **argv)
{
    SensorNoise g;
    FILE *f;
    long n, k;
    if (argc != 5) {
        fprintf(stderr, "usage: sensor_noise_dump SEED CHANNEL N FILE\n");
        return 2;
    }
    n = atol(argv[3]);
    f = fopen(argv[4], "wb"); /* binary: no newline translation on Windows */
    if (f == NULL) return 1;
    sensor_noise_seed(&g, strtoull(argv[1], NULL, 10), (uint32_t)strtoul(argv[2], NULL, 10));
    for (k = 0; k < n; k++) {
        const double x = sensor_noise_normal(&g);
        if (fwrite(&x, sizeof x, 1, f) != 1) return 1;
    }
    return fclose(f) != 0;
}
