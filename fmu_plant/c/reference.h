/* reference.h - the sinusoidal joint reference in C, mirroring fmu_plant/reference.py:
 * q_d,i(t) = offset_i + amplitude_i sin(omega_i t + phase_i) and its first two derivatives. */
#ifndef FMU_PLANT_REFERENCE_H
#define FMU_PLANT_REFERENCE_H

/* SinusoidReference.values: out[i] = q_d,i, out[p + i] = q_d,i', out[2 p + i] = q_d,i''. */
void reference_values(int p, const double *amplitude, const double *omega, const double *phase,
                      const double *offset, double t, double *out);

#endif /* FMU_PLANT_REFERENCE_H */
