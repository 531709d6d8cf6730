/* differentiator.c - see differentiator.h; mirrors fmu_controller/differentiator.py. */
#include "differentiator.h"

#include <math.h>

/* differentiator.levant_step */
void levant_step(double *z0, double *z1, double f, double lipschitz, double tau)
{
    const double sigma = *z0 - f;
    const double sgn = sigma > 0.0 ? 1.0 : (sigma < 0.0 ? -1.0 : 0.0);
    const double v0 = -CTL_LEVANT_LAMBDA1 * sqrt(lipschitz * fabs(sigma)) * sgn + *z1;
    const double z1_next = *z1 - tau * CTL_LEVANT_LAMBDA0 * lipschitz * sgn;
    *z0 = *z0 + tau * v0;
    *z1 = z1_next;
}

/* differentiator.lowpass_step */
double lowpass_step(double v, double v_meas, double tau_f, double dt)
{
    return v + dt / (tau_f + dt) * (v_meas - v);
}
