/* arm.h - the two-link arm of the paper (eqs 30-32) in C, mirroring fmu_plant/arm.py function
 * by function: the parameter checks of ArmParams, the packed constants (ArmParams._k), the
 * closed-form right-hand side (_rhs) and the fixed-step integrators (_rk4, _dp5) with the
 * sub-step count of ArmSimulator.n_substeps. Same operations in the same order, so that the
 * results equal the Python ones bit for bit on the same libm. Plain data, no allocation. */
#ifndef FMU_PLANT_ARM_H
#define FMU_PLANT_ARM_H

#include <stddef.h>

/* The physical parameters (ArmParams). */
typedef struct {
    double l1, l2, m1, m2, g;
    int mass_variation;
    double dm1, dm2, mass_freq;
    int disturbance;
    double d_amp[2];
    double d_freq;
    double d_vel[2];
    double d_pos[2];
    int coriolis_paper; /* 1: the Coriolis matrix as printed; 0: the Lagrangian one */
} ArmParams;

/* The packed constants of the right-hand side (ArmParams._k). */
typedef struct {
    double l1, l2, m1, m2, g, dm1, dm2, mf;
    int mv, dist;
    double da1, da2, df, dv1, dv2, dp1, dp2, csgn;
} ArmConstants;

typedef enum { ARM_DP5 = 0, ARM_RK4 = 1 } ArmIntegrator;

/* How a message writes a real (the model file's formatter: Python's repr). */
typedef void (*ArmFormat)(char *buffer, size_t capacity, double x);

/* The ArmParams checks: 0 when valid, else 1 with the message (the Python wording, reals
 * written by `format`). */
int arm_params_check(const ArmParams *p, ArmFormat format, char *message, size_t capacity);
void arm_constants(const ArmParams *p, ArmConstants *k);

/* _rhs: (dq1, dq2, ddq1, ddq2) of eqs 30-31 at (t, x) with torques (u1, u2). */
void arm_rhs(double t, double q1, double q2, double w1, double w2, double u1, double u2,
             const ArmConstants *k, double out[4]);

/* n fixed steps of h / n from (t, x) with u held; x is updated in place (_rk4, _dp5). */
void arm_rk4(double t, double h, long n, double x[4], double u1, double u2,
             const ArmConstants *k);
void arm_dp5(double t, double h, long n, double x[4], double u1, double u2,
             const ArmConstants *k);

/* ArmSimulator.n_substeps: max(1, ceil(h / substep - 1e-9)); -1 when above `limit`. */
long arm_n_substeps(double h, double substep, long limit);


#endif /* FMU_PLANT_ARM_H */
