/* signal_reference.c - see signal_reference.h; mirrors fmu_plant/reference.py. */
#include "signal_reference.h"

#include <math.h>

/* smooth_step_polynomials: P_0 = T, P_(m+1) = P_m'(T) (1 - T^2). */
void signal_step_polynomials(int n, int stride, double *polys)
{
    int m, i;
    for (i = 0; i < (n + 1) * stride; ++i)
        polys[i] = 0.0;
    polys[1] = 1.0;
    for (m = 0; m < n; ++m) {
        const double *c = polys + m * stride;       /* P_m: m + 2 coefficients */
        double *nxt = polys + (m + 1) * stride;     /* P_(m+1): m + 3 coefficients */
        for (i = 1; i < m + 2; ++i) {
            const double v = (double)i * c[i];      /* P_m' */
            nxt[i - 1] += v;
            nxt[i + 1] -= v;
        }
    }
}

void signal_reference_values(int p, int n, int sines, int steps, const double *offset,
                             const double *amplitude, const double *omega, const double *phase,
                             const double *height, const double *time, const double *rise,
                             const double *polys, int stride, double t, double *out)
{
    int i, j, m, l;
    for (i = 0; i < (n + 1) * p; ++i)
        out[i] = 0.0;
    for (i = 0; i < p; ++i) {
        out[i] = offset[i];
        for (j = 0; j < sines; ++j) {
            const double a = amplitude[i * sines + j], w = omega[i * sines + j];
            const double arg = w * t + phase[i * sines + j];
            const double sn = sin(arg), cs = cos(arg);
            const double cyc[4] = {sn, cs, -sn, -cs};
            double wm = 1.0;
            for (m = 0; m <= n; ++m) {
                out[m * p + i] += a * wm * cyc[m % 4];
                wm *= w;
            }
        }
        for (j = 0; j < steps; ++j) {
            const double tau = rise[i * steps + j];
            const double tn = tanh((t - time[i * steps + j]) / tau);
            double scale = height[i * steps + j] / 2.0;
            for (m = 0; m <= n; ++m) {
                const double *c = polys + m * stride;
                double val = 0.0;
                for (l = m + 1; l >= 0; --l) /* Horner over the m + 2 coefficients */
                    val = val * tn + c[l];
                out[m * p + i] += scale * (m == 0 ? (1.0 + val) : val);
                scale /= tau;
            }
        }
    }
}
