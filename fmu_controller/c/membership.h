/* membership.h - the fuzzy partition of one input's universe (membership.py).
 *
 * One partition holds the n_sets sets of one input over its universe [lo, hi] and evaluates
 * all of them at once: lower and upper grades (eq. 2's mu^L, mu^R; equal for type-1 sets).
 * The family is fixed at build time (CTL_MF): Gaussian sets with an uncertain standard
 * deviation (GaussianPartition), with an uncertain mean (GaussianMeanPartition), or
 * triangles (TrapezoidPartition from triangular_partition).
 */
#ifndef FMU_CONTROLLER_MEMBERSHIP_H
#define FMU_CONTROLLER_MEMBERSHIP_H

#include "controller_config.h"

#define CTL_MF_GAUSS_STD 1
#define CTL_MF_GAUSS_MEAN 2
#define CTL_MF_TRIANGULAR 3

typedef struct {
    double lo, hi;                  /* universe; inputs are clipped to it */
    double centers[CTL_N_SETS];
#if CTL_MF == CTL_MF_GAUSS_STD
    double k_lower[CTL_N_SETS];     /* -1 / (2 sigma_lower^2) */
    double k_upper[CTL_N_SETS];     /* -1 / (2 sigma_upper^2) */
#elif CTL_MF == CTL_MF_GAUSS_MEAN
    double spread[CTL_N_SETS];      /* the mean is uncertain in [c - spread, c + spread] */
    double k[CTL_N_SETS];           /* -1 / (2 sigma^2) */
#else
    double lower[CTL_N_SETS][5];    /* (a, b, c, d, height) of each lower MF */
    double upper[CTL_N_SETS][5];    /* and of each upper MF */
#endif
} Partition;

/* membership.make_partition(CTL_MF, radius, CTL_N_SETS, it2 = CTL_IT2, fou, t1_width):
 * gaussian_partition (sigma = CTL_SIGMA_*_FRAC spacings), the gauss_mean partition (spread
 * CTL_MEAN_SPREAD_FRAC, sigma CTL_SIGMA_LOWER_FRAC spacings) or triangular_partition (upper
 * triangles widened and lower ones narrowed by CTL_TRI_FOU spacings). */
void make_partition(Partition *part, double radius);

/* Partition.clip: x clipped to [lo, hi]; *clipped set to 1 when it was outside. */
double partition_clip(const Partition *part, double x, int *clipped);

/* Partition.grades: lower and upper grade of every set at the clipped x (eq. 2). */
void partition_grades(const Partition *part, double x, double lower[CTL_N_SETS],
                      double upper[CTL_N_SETS]);

#endif /* FMU_CONTROLLER_MEMBERSHIP_H */
