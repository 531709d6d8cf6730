/* differentiator.h - velocity estimates from positions alone (differentiator.py), an option
 * beyond the paper: Levant's first-order robust exact differentiator and a first-order
 * low-pass of the measured velocity, each a pure step over one joint and one sample. */
#ifndef FMU_CONTROLLER_DIFFERENTIATOR_H
#define FMU_CONTROLLER_DIFFERENTIATOR_H

#define CTL_LEVANT_LAMBDA0 1.1 /* differentiator.LEVANT_LAMBDA0 */
#define CTL_LEVANT_LAMBDA1 1.5 /* differentiator.LEVANT_LAMBDA1 */

/* differentiator.levant_step: one forward-Euler step of
 *   z0' = -lambda_1 L^(1/2) |z0 - f|^(1/2) sign(z0 - f) + z1,  z1' = -lambda_0 L sign(z0 - f)
 * over tau with the measurement f held; *z0, *z1 are updated in place. */
void levant_step(double *z0, double *z1, double f, double lipschitz, double tau);

/* differentiator.lowpass_step: one backward-Euler step of tau_f v' = v_meas - v over dt. */
double lowpass_step(double v, double v_meas, double tau_f, double dt);

#endif /* FMU_CONTROLLER_DIFFERENTIATOR_H */
