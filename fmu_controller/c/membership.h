/* membership.h - Gaussian partitions with an uncertain standard deviation (membership.py).
 *
 * One partition holds the n_sets Gaussian sets of one input over its universe [lo, hi]; the
 * lower MF uses sigma_lower, the upper sigma_upper (eq. 2's mu^L, mu^R). A type-1 partition has
 * equal sigmas, so both rows of the grades are equal.
 */
#ifndef FMU_CONTROLLER_MEMBERSHIP_H
#define FMU_CONTROLLER_MEMBERSHIP_H

#include "controller_config.h"

typedef struct {
    double lo, hi;                  /* universe; inputs are clipped to it */
    double centers[CTL_N_SETS];
    double k_lower[CTL_N_SETS];     /* -1 / (2 sigma_lower^2) */
    double k_upper[CTL_N_SETS];     /* -1 / (2 sigma_upper^2) */
} GaussianPartition;

/* membership.gaussian_partition + GaussianPartition.gaussian_parameters: n_sets Gaussians
 * evenly over [-radius, radius], sigma = frac * spacing (frac_lower = frac_upper for type-1). */
void gaussian_partition(GaussianPartition *part, double radius, double frac_lower,
                        double frac_upper);

/* Partition.clip: x clipped to [lo, hi]; *clipped set to 1 when it was outside. */
double partition_clip(const GaussianPartition *part, double x, int *clipped);

/* GaussianPartition.grades: lower and upper grade of every set at the clipped x,
 * exp(k (x - c)^2) (eq. 2). */
void partition_grades(const GaussianPartition *part, double x, double lower[CTL_N_SETS],
                      double upper[CTL_N_SETS]);

#endif /* FMU_CONTROLLER_MEMBERSHIP_H */
