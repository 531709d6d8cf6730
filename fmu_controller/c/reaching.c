/* reaching.c - see reaching.h; mirrors fmu_controller/reaching.py. */
#include "reaching.h"

#include <math.h>

/* reaching._sign */
static double sign_of(double v)
{
    return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0);
}

/* reaching.z_integrand */
void z_integrand(const double s[CTL_P], const double phi[CTL_P], double out[CTL_P])
{
    int i;
    for (i = 0; i < CTL_P; ++i) {
        if (phi[i] == 0.0) {
            out[i] = sign_of(s[i]);
        } else {
            const double r = s[i] / phi[i];
            const double lo = r < -1.0 ? -1.0 : r; /* max(r, -1.0) */
            out[i] = lo > 1.0 ? 1.0 : lo;          /* min(., 1.0) */
        }
    }
}

/* FuzzySuperTwisting.evaluate (eqs 21, 24): u_a = (xi_a . theta_a) z, u_b = (xi_b . theta_b)
 * |s|^0.5; factors s_adapt z (theta_a) and s_adapt |s|^0.5 (theta_b).
 * SuperTwisting.evaluate (eq. 35): -alpha z - beta |s|^0.5 sign(s).
 * SignLaw.evaluate (eq. 34): -mu sign(s). */
void reaching_evaluate(const ReachingGains *g, const double s[CTL_P], const double z[CTL_P],
                       const double *y_gain, const double s_adapt[CTL_P], double u_st[CTL_P],
                       double *factor)
{
    int i;
    for (i = 0; i < CTL_P; ++i) {
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
        const double root = sqrt(fabs(s[i]));
        u_st[i] = y_gain[i] * z[i] + y_gain[CTL_P + i] * root;
        factor[i] = s_adapt[i] * z[i];
        factor[CTL_P + i] = s_adapt[i] * root;
        (void)g;
#elif CTL_REACHING == CTL_REACHING_SUPER_TWISTING
        u_st[i] = -g->alpha[i] * z[i] - g->beta[i] * sqrt(fabs(s[i])) * sign_of(s[i]);
        (void)y_gain;
        (void)s_adapt;
        (void)factor;
#else
        u_st[i] = -g->mu[i] * sign_of(s[i]);
        (void)z;
        (void)y_gain;
        (void)s_adapt;
        (void)factor;
#endif
    }
}

/* FuzzySuperTwisting.gains: a_i = -(xi_a . theta_a), b_i = -(xi_b . theta_b) sign(s_i)
 * (sign(0) = +1); SuperTwisting.gains: [alpha_i, beta_i]; SignLaw.gains: [mu_i, 0]. */
void reaching_gains(const ReachingGains *g, const double s[CTL_P], const double *y_gain,
                    double gain_a[CTL_P], double gain_b[CTL_P])
{
    int i;
    for (i = 0; i < CTL_P; ++i) {
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
        gain_a[i] = -y_gain[i];
        gain_b[i] = s[i] >= 0.0 ? -y_gain[CTL_P + i] : y_gain[CTL_P + i];
        (void)g;
#elif CTL_REACHING == CTL_REACHING_SUPER_TWISTING
        gain_a[i] = g->alpha[i];
        gain_b[i] = g->beta[i];
        (void)s;
        (void)y_gain;
#else
        gain_a[i] = g->mu[i];
        gain_b[i] = 0.0;
        (void)s;
        (void)y_gain;
#endif
    }
}
