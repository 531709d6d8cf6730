/* signal_reference.h - the generic reference of fmu_plant/reference.py (SignalReference) in C:
 * p channels, derivatives up to order n; channel i is
 *   x_d,i(t) = offset_i + sum_m amplitude_im sin(omega_im t + phase_im)
 *              + sum_q height_iq (1 + tanh((t - time_iq) / rise_iq)) / 2,
 * its derivatives in closed form (the tanh step's through the polynomials P_m of
 * smooth_step_polynomials). Tables are row-major p x S (sinusoids) and p x Q (steps). */
#ifndef FMU_PLANT_SIGNAL_REFERENCE_H
#define FMU_PLANT_SIGNAL_REFERENCE_H

/* smooth_step_polynomials: the coefficients (ascending powers of T) of P_0 .. P_n with
 * d^m/dz^m tanh(z) = P_m(tanh z); row m of `polys` (row stride `stride` >= n + 2) holds the
 * m + 2 coefficients of P_m. */
void signal_step_polynomials(int n, int stride, double *polys);

/* SignalReference.values: out[m p + i] = x_d,i^(m) at t, m = 0..n (the same operations in the
 * same order as the numpy-free Python code). */
void signal_reference_values(int p, int n, int sines, int steps, const double *offset,
                             const double *amplitude, const double *omega, const double *phase,
                             const double *height, const double *time, const double *rise,
                             const double *polys, int stride, double t, double *out);

#endif /* FMU_PLANT_SIGNAL_REFERENCE_H */
