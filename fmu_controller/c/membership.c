/* membership.c - see membership.h; mirrors fmu_controller/membership.py. */
#include "membership.h"

#include <math.h>

/* gaussian_partition(radius, n_sets, fou, t1_width) and gaussian_parameters(): centres by
 * numpy.linspace(-r, r, n) (i * step + start, the last one set to stop), spacing 2 r / (n - 1)
 * (r for a single set), k = -0.5 / sigma^2. */
void gaussian_partition(GaussianPartition *part, double radius, double frac_lower,
                        double frac_upper)
{
    const int n = CTL_N_SETS;
    double spacing, sl, su;
    int i;
    part->lo = -radius;
    part->hi = radius;
    if (n > 1) {
        const double step = (radius - (-radius)) / (double)(n - 1);
        for (i = 0; i < n; ++i)
            part->centers[i] = (double)i * step + (-radius);
        part->centers[n - 1] = radius;
        spacing = 2.0 * radius / (double)(n - 1);
    } else {
        part->centers[0] = 0.0;
        spacing = radius;
    }
    sl = frac_lower * spacing;
    su = frac_upper * spacing;
    for (i = 0; i < n; ++i) {
        part->k_lower[i] = -0.5 / (sl * sl);
        part->k_upper[i] = -0.5 / (su * su);
    }
}

/* Partition.clip */
double partition_clip(const GaussianPartition *part, double x, int *clipped)
{
    if (x < part->lo) {
        *clipped = 1;
        return part->lo;
    }
    if (x > part->hi) {
        *clipped = 1;
        return part->hi;
    }
    *clipped = 0;
    return x;
}

/* GaussianPartition.grades: exp(k * (x - c)**2) for the lower and the upper MF (eq. 2). */
void partition_grades(const GaussianPartition *part, double x, double lower[CTL_N_SETS],
                      double upper[CTL_N_SETS])
{
    int i;
    for (i = 0; i < CTL_N_SETS; ++i) {
        const double d = x - part->centers[i];
        const double d2 = d * d;
        lower[i] = exp(part->k_lower[i] * d2);
        upper[i] = (part->k_upper[i] == part->k_lower[i]) ? lower[i]
                                                           : exp(part->k_upper[i] * d2);
    }
}
