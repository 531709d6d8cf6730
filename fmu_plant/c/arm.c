/* arm.c - the two-link arm in C (see arm.h); mirrors fmu_plant/arm.py. */
#include "arm.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int not_finite(const char *name, double v, ArmFormat format, char *message,
                      size_t capacity)
{
    char text[32];
    if (isfinite(v)) return 0;
    format(text, sizeof text, v);
    snprintf(message, capacity, "%s must be a finite real number, got %s", name, text);
    return 1;
}

int arm_params_check(const ArmParams *p, ArmFormat format, char *message, size_t capacity)
{
    const char *pos_names[4] = {"l1", "l2", "m1", "m2"};
    const double pos_values[4] = {p->l1, p->l2, p->m1, p->m2};
    const char *fin_names[5] = {"g", "dm1", "dm2", "mass_freq", "d_freq"};
    const double fin_values[5] = {p->g, p->dm1, p->dm2, p->mass_freq, p->d_freq};
    const char *pair_names[6] = {"d_amp[1]", "d_amp[2]", "d_vel[1]", "d_vel[2]", "d_pos[1]",
                                 "d_pos[2]"};
    const double pair_values[6] = {p->d_amp[0], p->d_amp[1], p->d_vel[0], p->d_vel[1],
                                   p->d_pos[0], p->d_pos[1]};
    char a[32], b[32];
    int i;
    for (i = 0; i < 4; i++) {
        if (not_finite(pos_names[i], pos_values[i], format, message, capacity)) return 1;
        if (pos_values[i] <= 0.0) {
            format(a, sizeof a, pos_values[i]);
            snprintf(message, capacity, "%s must be > 0 (range (0, inf)), got %s", pos_names[i],
                     a);
            return 1;
        }
    }
    for (i = 0; i < 5; i++)
        if (not_finite(fin_names[i], fin_values[i], format, message, capacity)) return 1;
    for (i = 0; i < 6; i++)
        if (not_finite(pair_names[i], pair_values[i], format, message, capacity)) return 1;
    if (p->mass_variation) {
        if (fabs(p->dm1) >= p->m1) {
            format(a, sizeof a, p->m1);
            format(b, sizeof b, p->dm1);
            snprintf(message, capacity,
                     "dm1 must satisfy |dm1| < m1 = %s (range (-m1, m1)), got %s", a, b);
            return 1;
        }
        if (fabs(p->dm2) >= p->m2) {
            format(a, sizeof a, p->m2);
            format(b, sizeof b, p->dm2);
            snprintf(message, capacity,
                     "dm2 must satisfy |dm2| < m2 = %s (range (-m2, m2)), got %s", a, b);
            return 1;
        }
    }
    return 0;
}

void arm_constants(const ArmParams *p, ArmConstants *k)
{
    const int mv = p->mass_variation != 0, dist = p->disturbance != 0;
    k->l1 = p->l1;
    k->l2 = p->l2;
    k->m1 = p->m1;
    k->m2 = p->m2;
    k->g = p->g;
    k->dm1 = mv ? p->dm1 : 0.0;
    k->dm2 = mv ? p->dm2 : 0.0;
    k->mf = p->mass_freq;
    k->mv = mv;
    k->dist = dist;
    k->da1 = dist ? p->d_amp[0] : 0.0;
    k->da2 = dist ? p->d_amp[1] : 0.0;
    k->df = p->d_freq;
    k->dv1 = dist ? p->d_vel[0] : 0.0;
    k->dv2 = dist ? p->d_vel[1] : 0.0;
    k->dp1 = dist ? p->d_pos[0] : 0.0;
    k->dp2 = dist ? p->d_pos[1] : 0.0;
    k->csgn = p->coriolis_paper ? -1.0 : 1.0;
}

void arm_rhs(double t, double q1, double q2, double w1, double w2, double u1, double u2,
             const ArmConstants *k, double out[4])
{
    double m1 = k->m1, m2 = k->m2;
    const double l1 = k->l1, l2 = k->l2, g = k->g;
    double s1, c1, s2, c2, m2l1l2, mp, cp, tau1, tau2, a, dd, det;
    if (k->mv) {
        const double sm = sin(k->mf * t);
        m1 = m1 + k->dm1 * sm;
        m2 = m2 + k->dm2 * sm;
    }
    s1 = sin(q1);
    c1 = cos(q1);
    s2 = sin(q2);
    c2 = cos(q2);
    m2l1l2 = m2 * l1 * l2;
    mp = m2l1l2 * (s1 * s2 + c1 * c2); /* M' = m2 l1 l2 cos(q1 - q2) */
    cp = m2l1l2 * (c1 * s2 - s1 * c2); /* C' = m2 l1 l2 sin(q2 - q1) */
    if (k->dist) {
        const double sd = sin(k->df * t);
        u1 = u1 + k->da1 * sd + k->dv1 * sin(w1) + k->dp1 * q1;
        u2 = u2 + k->da2 * sd + k->dv2 * sin(w2) + k->dp2 * q2;
    }
    tau1 = u1 + cp * w2 * w2 + (m1 + m2) * l1 * g * s1;
    tau2 = u2 - k->csgn * cp * w1 * w1 + m2 * l2 * g * s2;
    a = (m1 + m2) * l1 * l1;
    dd = m2 * l2 * l2;
    det = a * dd - mp * mp;
    out[0] = w1;
    out[1] = w2;
    out[2] = (dd * tau1 - mp * tau2) / det;
    out[3] = (a * tau2 - mp * tau1) / det;
}

void arm_rk4(double t, double h, long n, double x[4], double u1, double u2,
             const ArmConstants *k)
{
    const double dt = h / (double)n;
    const double half = 0.5 * dt;
    const double sixth = dt / 6.0;
    double q1 = x[0], q2 = x[1], w1 = x[2], w2 = x[3];
    double a[4], b[4], c[4], d[4];
    long i;
    for (i = 0; i < n; i++) {
        const double ti = t + (double)i * dt; /* computed, never accumulated */
        const double th = ti + half;
        arm_rhs(ti, q1, q2, w1, w2, u1, u2, k, a);
        arm_rhs(th, q1 + half * a[0], q2 + half * a[1], w1 + half * a[2], w2 + half * a[3], u1,
                u2, k, b);
        arm_rhs(th, q1 + half * b[0], q2 + half * b[1], w1 + half * b[2], w2 + half * b[3], u1,
                u2, k, c);
        arm_rhs(ti + dt, q1 + dt * c[0], q2 + dt * c[1], w1 + dt * c[2], w2 + dt * c[3], u1, u2,
                k, d);
        q1 += sixth * (a[0] + 2.0 * (b[0] + c[0]) + d[0]);
        q2 += sixth * (a[1] + 2.0 * (b[1] + c[1]) + d[1]);
        w1 += sixth * (a[2] + 2.0 * (b[2] + c[2]) + d[2]);
        w2 += sixth * (a[3] + 2.0 * (b[3] + c[3]) + d[3]);
    }
    x[0] = q1;
    x[1] = q2;
    x[2] = w1;
    x[3] = w2;
}

/* Dormand & Prince (1980), the 5th-order solution of their 5(4) pair (as in arm.py). */
#define C2 (1.0 / 5.0)
#define C3 (3.0 / 10.0)
#define C4 (4.0 / 5.0)
#define C5 (8.0 / 9.0)
#define A21 (1.0 / 5.0)
#define A31 (3.0 / 40.0)
#define A32 (9.0 / 40.0)
#define A41 (44.0 / 45.0)
#define A42 (-56.0 / 15.0)
#define A43 (32.0 / 9.0)
#define A51 (19372.0 / 6561.0)
#define A52 (-25360.0 / 2187.0)
#define A53 (64448.0 / 6561.0)
#define A54 (-212.0 / 729.0)
#define A61 (9017.0 / 3168.0)
#define A62 (-355.0 / 33.0)
#define A63 (46732.0 / 5247.0)
#define A64 (49.0 / 176.0)
#define A65 (-5103.0 / 18656.0)
#define B1 (35.0 / 384.0)
#define B3 (500.0 / 1113.0)
#define B4 (125.0 / 192.0)
#define B5 (-2187.0 / 6784.0)
#define B6 (11.0 / 84.0)

void arm_dp5(double t, double h, long n, double x[4], double u1, double u2,
             const ArmConstants *k)
{
    const double dt = h / (double)n;
    double q1 = x[0], q2 = x[1], w1 = x[2], w2 = x[3];
    double a[4], b[4], c[4], d[4], g[4], r[4];
    long i;
    for (i = 0; i < n; i++) {
        const double ti = t + (double)i * dt; /* computed, never accumulated */
        double e1, e2, e3, e4, e5;
        const double dd = dt * A21;
        arm_rhs(ti, q1, q2, w1, w2, u1, u2, k, a);
        arm_rhs(ti + C2 * dt, q1 + dd * a[0], q2 + dd * a[1], w1 + dd * a[2], w2 + dd * a[3],
                u1, u2, k, b);
        e1 = dt * A31;
        e2 = dt * A32;
        arm_rhs(ti + C3 * dt, q1 + e1 * a[0] + e2 * b[0], q2 + e1 * a[1] + e2 * b[1],
                w1 + e1 * a[2] + e2 * b[2], w2 + e1 * a[3] + e2 * b[3], u1, u2, k, c);
        e1 = dt * A41;
        e2 = dt * A42;
        e3 = dt * A43;
        arm_rhs(ti + C4 * dt, q1 + e1 * a[0] + e2 * b[0] + e3 * c[0],
                q2 + e1 * a[1] + e2 * b[1] + e3 * c[1], w1 + e1 * a[2] + e2 * b[2] + e3 * c[2],
                w2 + e1 * a[3] + e2 * b[3] + e3 * c[3], u1, u2, k, d);
        e1 = dt * A51;
        e2 = dt * A52;
        e3 = dt * A53;
        e4 = dt * A54;
        arm_rhs(ti + C5 * dt, q1 + e1 * a[0] + e2 * b[0] + e3 * c[0] + e4 * d[0],
                q2 + e1 * a[1] + e2 * b[1] + e3 * c[1] + e4 * d[1],
                w1 + e1 * a[2] + e2 * b[2] + e3 * c[2] + e4 * d[2],
                w2 + e1 * a[3] + e2 * b[3] + e3 * c[3] + e4 * d[3], u1, u2, k, g);
        e1 = dt * A61;
        e2 = dt * A62;
        e3 = dt * A63;
        e4 = dt * A64;
        e5 = dt * A65;
        arm_rhs(ti + dt, q1 + e1 * a[0] + e2 * b[0] + e3 * c[0] + e4 * d[0] + e5 * g[0],
                q2 + e1 * a[1] + e2 * b[1] + e3 * c[1] + e4 * d[1] + e5 * g[1],
                w1 + e1 * a[2] + e2 * b[2] + e3 * c[2] + e4 * d[2] + e5 * g[2],
                w2 + e1 * a[3] + e2 * b[3] + e3 * c[3] + e4 * d[3] + e5 * g[3], u1, u2, k, r);
        q1 += dt * (B1 * a[0] + B3 * c[0] + B4 * d[0] + B5 * g[0] + B6 * r[0]);
        q2 += dt * (B1 * a[1] + B3 * c[1] + B4 * d[1] + B5 * g[1] + B6 * r[1]);
        w1 += dt * (B1 * a[2] + B3 * c[2] + B4 * d[2] + B5 * g[2] + B6 * r[2]);
        w2 += dt * (B1 * a[3] + B3 * c[3] + B4 * d[3] + B5 * g[3] + B6 * r[3]);
    }
    x[0] = q1;
    x[1] = q2;
    x[2] = w1;
    x[3] = w2;
}

long arm_n_substeps(double h, double substep, long limit)
{
    const double n = ceil(h / substep - 1e-9);
    if (!(n <= (double)limit)) return -1;
    return n < 1.0 ? 1 : (long)n;
}
