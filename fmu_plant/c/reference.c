/* reference.c - the sinusoidal reference (see reference.h); mirrors SinusoidReference.values. */
#include "reference.h"

#include <math.h>

void reference_values(int p, const double *amplitude, const double *omega, const double *phase,
                      const double *offset, double t, double *out)
{
    int i;
    for (i = 0; i < p; i++) {
        const double a = amplitude[i];
        const double w = omega[i];
        const double arg = w * t + phase[i];
        const double s = sin(arg);
        const double c = cos(arg);
        out[i] = offset[i] + a * s;
        out[p + i] = a * w * c;
        out[2 * p + i] = -a * w * w * s;
    }
}
