/* membership.c - see membership.h; mirrors fmu_controller/membership.py. */
#include "membership.h"

#include <math.h>

/* numpy.linspace(-r, r, n): i * step + start, the last one set to stop (a single set: 0). */
static void linspace_centers(double centers[CTL_N_SETS], double radius)
{
    int i;
    if (CTL_N_SETS == 1) {
        centers[0] = 0.0;
        return;
    }
    for (i = 0; i < CTL_N_SETS; ++i)
        centers[i] = (double)i * ((radius - (-radius)) / (double)(CTL_N_SETS - 1)) + (-radius);
    centers[CTL_N_SETS - 1] = radius;
}

#if CTL_MF == CTL_MF_TRIANGULAR
/* triangular_partition's tri(width): (left, c, c, right, 1), the outer shoulders at 10 r. */
static void triangles(double rows[CTL_N_SETS][5], const double centers[CTL_N_SETS],
                      double width, double big)
{
    int i;
    for (i = 0; i < CTL_N_SETS; ++i) {
        rows[i][0] = i > 0 ? centers[i] - width : -big;
        rows[i][1] = centers[i];
        rows[i][2] = centers[i];
        rows[i][3] = i < CTL_N_SETS - 1 ? centers[i] + width : big;
        rows[i][4] = 1.0;
    }
}
#endif

/* make_partition: gaussian_partition + GaussianPartition.gaussian_parameters (k =
 * -0.5 / sigma**2, sigma = frac * spacing, spacing 2 r / (n - 1) or r); the gauss_mean branch
 * (spread = 0.1 spacing for IT2, 0 for type-1; sigma = t1_width spacing); triangular_partition
 * (h = c[1] - c[0], lower width h (1 - f), upper h (1 + f)). */
void make_partition(Partition *part, double radius)
{
    const double spacing = CTL_N_SETS > 1 ? 2.0 * radius / (double)(CTL_N_SETS - 1) : radius;
    int i;
    part->lo = -radius;
    part->hi = radius;
    linspace_centers(part->centers, radius);
#if CTL_MF == CTL_MF_GAUSS_STD
    for (i = 0; i < CTL_N_SETS; ++i) {
        const double sl = CTL_SIGMA_LOWER_FRAC * spacing, su = CTL_SIGMA_UPPER_FRAC * spacing;
        part->k_lower[i] = -0.5 / (sl * sl);
        part->k_upper[i] = -0.5 / (su * su);
    }
#elif CTL_MF == CTL_MF_GAUSS_MEAN
    for (i = 0; i < CTL_N_SETS; ++i) {
        const double sigma = CTL_SIGMA_LOWER_FRAC * spacing;
        part->spread[i] = CTL_MEAN_SPREAD_FRAC * spacing;
        part->k[i] = -0.5 / (sigma * sigma);
    }
#else
    {
        const double h = part->centers[1] - part->centers[0];
        triangles(part->lower, part->centers, h * (1.0 - CTL_TRI_FOU), 10.0 * radius);
        triangles(part->upper, part->centers, h * (1.0 + CTL_TRI_FOU), 10.0 * radius);
    }
    (void)spacing;
    (void)i;
#endif
}

/* Partition.clip */
double partition_clip(const Partition *part, double x, int *clipped)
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

#if CTL_MF == CTL_MF_TRIANGULAR
/* membership._trapezoid: h clip(min(rise, fall), 0, 1) with rise = (x - a) / (b - a) (a step
 * at a when b == a) and fall = (d - x) / (d - c) (a step at d when d == c). */
static double trapezoid(double x, const double p[5])
{
    const double rise = p[1] > p[0] ? (x - p[0]) / (p[1] - p[0]) : (x >= p[0] ? 1.0 : 0.0);
    const double fall = p[3] > p[2] ? (p[3] - x) / (p[3] - p[2]) : (x <= p[3] ? 1.0 : 0.0);
    double g = rise < fall ? rise : fall;
    g = g < 0.0 ? 0.0 : (g > 1.0 ? 1.0 : g);
    return p[4] * g;
}
#endif

/* GaussianPartition.grades: exp(k (x - c)**2); GaussianMeanPartition.grades: lower
 * min(g1, g2), upper 1 between the two means, else max(g1, g2); TrapezoidPartition.grades. */
void partition_grades(const Partition *part, double x, double lower[CTL_N_SETS],
                      double upper[CTL_N_SETS])
{
    int i;
    for (i = 0; i < CTL_N_SETS; ++i) {
#if CTL_MF == CTL_MF_GAUSS_STD
        const double d = x - part->centers[i];
        const double d2 = d * d;
        lower[i] = exp(part->k_lower[i] * d2);
        upper[i] = (part->k_upper[i] == part->k_lower[i]) ? lower[i]
                                                           : exp(part->k_upper[i] * d2);
#elif CTL_MF == CTL_MF_GAUSS_MEAN
        const double c = part->centers[i], s = part->spread[i];
        const double d1 = x - (c - s), d2 = x - (c + s);
        const double g1 = exp(part->k[i] * (d1 * d1)), g2 = exp(part->k[i] * (d2 * d2));
        lower[i] = g1 < g2 ? g1 : g2;
        upper[i] = fabs(x - c) <= s ? 1.0 : (g1 > g2 ? g1 : g2);
#else
        lower[i] = trapezoid(x, part->lower[i]);
        upper[i] = trapezoid(x, part->upper[i]);
#endif
    }
}
