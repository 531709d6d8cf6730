/* reaching.h - the reaching laws u_ST (reaching.py): what IT2-AFSTC, FSTC and FSMC do
 * differently. z_i = integral sign(s_i) dt (DESIGN.md). */
#ifndef FMU_CONTROLLER_REACHING_H
#define FMU_CONTROLLER_REACHING_H

#include "controller_config.h"

#define CTL_REACHING_FUZZY_SUPER_TWISTING 1
#define CTL_REACHING_SUPER_TWISTING 2
#define CTL_REACHING_SIGN 3

/* The fixed gains of the baselines (alpha, beta: FSTC; mu: FSMC). */
typedef struct {
    double alpha[CTL_P], beta[CTL_P], mu[CTL_P];
} ReachingGains;

/* reaching.z_integrand: what z_i integrates, sign(s_i) (phi_i = 0, as published) or the
 * boundary layer sat(s_i / phi_i) = min(max(s_i / phi_i, -1), 1) (phi_i > 0, beyond the
 * paper). */
void z_integrand(const double s[CTL_P], const double phi[CTL_P], double out[CTL_P]);

/* ReachingLaw.evaluate: u_st (p values) and the factors of the law's adaptation
 * (theta' = -gamma * factor * xi; 2 p values for the fuzzy super-twisting law, none otherwise)
 * at s, z, the outputs y_gain of the law's fuzzy systems (a[1..p], b[1..p]) and s_adapt. */
void reaching_evaluate(const ReachingGains *g, const double s[CTL_P], const double z[CTL_P],
                       const double *y_gain, const double s_adapt[CTL_P], double u_st[CTL_P],
                       double *factor);

/* ReachingLaw.gains: the super-twisting gains [a_i, b_i] in effect (FSMC: [mu_i, 0]). */
void reaching_gains(const ReachingGains *g, const double s[CTL_P], const double *y_gain,
                    double gain_a[CTL_P], double gain_b[CTL_P]);

#endif /* FMU_CONTROLLER_REACHING_H */
