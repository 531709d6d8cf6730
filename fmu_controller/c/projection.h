/* projection.h - the projection of the G-hat consequents (projection.py), an option beyond
 * the paper (g_floor > 0): after every forward-Euler step of eq. 13 each rule's square block
 * [theta_m(i,j)]_{i,j < p} is made strictly row-diagonally dominant with margin g_floor,
 * keeping the sign sigma_i of G-hat(0)'s diagonal:
 *   d_m(i) = sum_{j < p, j != i} |theta_m(i,j)|,
 *   theta_m(i,i) <- sigma_i max(sigma_i theta_m(i,i), g_floor + d_m(i)),
 * so sigma_min(G-hat(x)) >= g_floor / sqrt(p) at every state. */
#ifndef FMU_CONTROLLER_PROJECTION_H
#define FMU_CONTROLLER_PROJECTION_H

#include "controller_config.h"

/* projection.project_g_hat, in place: theta_g holds the p k rows (i, j) of the G system in
 * i, j order (row i k + j at theta_g + (i k + j) rules), `rules` entries each. */
void project_g_hat(double *theta_g, int rules, const double diag_sign[CTL_P], double g_floor);

#endif /* FMU_CONTROLLER_PROJECTION_H */
