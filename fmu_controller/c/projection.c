/* projection.c - see projection.h; mirrors fmu_controller/projection.py. */
#include "projection.h"

#include <math.h>

/* projection.project_g_hat */
void project_g_hat(double *theta_g, int rules, const double diag_sign[CTL_P], double g_floor)
{
    int i, j, m;
    for (i = 0; i < CTL_P; ++i) {
        const double sgn = diag_sign[i];
        double *diag = theta_g + (i * CTL_K + i) * rules;
        for (m = 0; m < rules; ++m) {
            double off = 0.0, a, b;
            for (j = 0; j < CTL_P; ++j)
                if (j != i)
                    off = off + fabs(theta_g[(i * CTL_K + j) * rules + m]);
            a = sgn * diag[m];
            b = g_floor + off;
            diag[m] = sgn * (a >= b ? a : b);
        }
    }
}
