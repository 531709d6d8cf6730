/* controller.c - see controller.h; mirrors fmu_controller/controllers.py. */
#include "controller.h"

#include <math.h>
#include <string.h>

/* --- tiny algebra ------------------------------------------------------------------------ */

#if CTL_P == 2 && CTL_K == 2
/* controllers._pinv_2x2: closed-form G^-1 v of G = [[a, b], [c, d]] and sigma_min; returns 0
 * (use the SVD) when G is too close to singular for the inverse. */
static int pinv_2x2(double a, double b, double c, double d, double v1, double v2,
                    double u[2], double *sigma_min)
{
    const double fro2 = a * a + b * b + c * c + d * d;
    const double det = a * d - b * c;
    const double disc = fro2 * fro2 - 4.0 * det * det;
    const double smax = sqrt(0.5 * (fro2 + sqrt(disc > 0.0 ? disc : 0.0)));
    const double smin = smax > 0.0 ? fabs(det) / smax : 0.0;
    *sigma_min = smin;
    if (smax > 0.0 && smin >= CTL_PINV_RCOND * smax) {
        u[0] = (d * v1 - b * v2) / det;
        u[1] = (a * v2 - c * v1) / det;
        return 1;
    }
    return 0;
}
#endif

#if !(CTL_P == 1 && CTL_K == 1)
/* One-sided (Hestenes) Jacobi on the rows of G: W = G^T V with orthogonal columns w_i, so
 * G = V diag(sigma) (W diag(1/sigma))^T and G^+ v = sum_i w_i (V^T v)_i / sigma_i^2 over
 * sigma_i > rcond sigma_max (numpy.linalg.pinv's cutoff). sigma (p values, unsorted). */
static void jacobi_svd(const double g[CTL_P * CTL_K], double w[CTL_P][CTL_K],
                       double vm[CTL_P][CTL_P], double sigma[CTL_P])
{
    int i, j, l, sweep;
    for (i = 0; i < CTL_P; ++i) {
        for (l = 0; l < CTL_K; ++l)
            w[i][l] = g[i * CTL_K + l];
        for (l = 0; l < CTL_P; ++l)
            vm[l][i] = (l == i) ? 1.0 : 0.0;
    }
    for (sweep = 0; sweep < 60; ++sweep) {
        int rotated = 0;
        for (i = 0; i < CTL_P; ++i) {
            for (j = i + 1; j < CTL_P; ++j) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, cs, sn;
                for (l = 0; l < CTL_K; ++l) {
                    alpha += w[i][l] * w[i][l];
                    beta += w[j][l] * w[j][l];
                    gamma += w[i][l] * w[j][l];
                }
                if (gamma == 0.0 || fabs(gamma) <= 1e-17 * sqrt(alpha * beta))
                    continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                cs = 1.0 / sqrt(1.0 + t * t);
                sn = cs * t;
                for (l = 0; l < CTL_K; ++l) {
                    const double wi = w[i][l], wj = w[j][l];
                    w[i][l] = cs * wi - sn * wj;
                    w[j][l] = sn * wi + cs * wj;
                }
                for (l = 0; l < CTL_P; ++l) {
                    const double vi = vm[l][i], vj = vm[l][j];
                    vm[l][i] = cs * vi - sn * vj;
                    vm[l][j] = sn * vi + cs * vj;
                }
            }
        }
        if (!rotated)
            break;
    }
    for (i = 0; i < CTL_P; ++i) {
        double n2 = 0.0;
        for (l = 0; l < CTL_K; ++l)
            n2 += w[i][l] * w[i][l];
        sigma[i] = sqrt(n2);
    }
}

static double min_of(const double *a, int n)
{
    double m = a[0];
    int i;
    for (i = 1; i < n; ++i)
        if (a[i] < m)
            m = a[i];
    return m;
}
#endif

/* controllers.pinv_apply (the SVD path of numpy.linalg.pinv; a 1 x 1 G as numpy's SVD gives
 * it: (1 / g) v). */
void pinv_apply(const double g[CTL_P * CTL_K], const double v[CTL_P], double u[CTL_K],
                double *sigma_min)
{
#if CTL_P == 1 && CTL_K == 1
    const double s = fabs(g[0]);
    *sigma_min = s;
    u[0] = s > CTL_PINV_RCOND * s ? (1.0 / g[0]) * v[0] : 0.0;
    if (!isfinite(s)) { /* a non-finite G: no pseudo-inverse (numpy's SVD raises) */
        u[0] = NAN;
        *sigma_min = NAN;
    }
#else
    double w[CTL_P][CTL_K], vm[CTL_P][CTL_P], sigma[CTL_P], smax = 0.0;
    int i, l;
#if CTL_P == 2 && CTL_K == 2
    if (pinv_2x2(g[0], g[1], g[2], g[3], v[0], v[1], u, sigma_min))
        return;
#endif
    jacobi_svd(g, w, vm, sigma);
    for (i = 0; i < CTL_P; ++i)
        if (sigma[i] > smax)
            smax = sigma[i];
    for (l = 0; l < CTL_K; ++l)
        u[l] = 0.0;
    for (i = 0; i < CTL_P; ++i)
        if (!isfinite(sigma[i])) { /* a NaN/inf singular value is not "below the cutoff":
                                     * no pseudo-inverse (numpy's SVD raises) */
            for (l = 0; l < CTL_K; ++l)
                u[l] = NAN;
            *sigma_min = NAN;
            return;
        }
    for (i = 0; i < CTL_P; ++i) {
        double proj = 0.0;
        if (!(sigma[i] > CTL_PINV_RCOND * smax))
            continue;
        for (l = 0; l < CTL_P; ++l)
            proj += vm[l][i] * v[l];
        proj = proj / sigma[i] / sigma[i];
        for (l = 0; l < CTL_K; ++l)
            u[l] += w[i][l] * proj;
    }
    *sigma_min = min_of(sigma, CTL_P);
#endif
}

/* sigma_min of G (Controller.reset: numpy.linalg.svd(g_hat0)[-1]). */
static double sigma_min_of(const double g[CTL_P * CTL_K])
{
#if CTL_P == 1 && CTL_K == 1
    return fabs(g[0]);
#else
    double w[CTL_P][CTL_K], vm[CTL_P][CTL_P], sigma[CTL_P];
    jacobi_svd(g, w, vm, sigma);
    return min_of(sigma, CTL_P);
#endif
}

/* --- construction -------------------------------------------------------------------------- */

/* lam ** e as numpy evaluates it for an integer exponent (0: one, 1: copy, 2: square). */
static double int_power(double x, int e)
{
    if (e == 0)
        return 1.0;
    if (e == 1)
        return x;
    if (e == 2)
        return x * x;
    return pow(x, (double)e);
}

static double binomial(int n, int r)
{
    double b = 1.0;
    int i;
    for (i = 1; i <= r; ++i)
        b = b * (double)(n - r + i) / (double)i; /* exact for the small n of a state order */
    return b;
}

/* controllers.sliding_surface_weights (eq. 7): a_m = C(n-1, n-1-m) lambda^(n-1-m). */
static void sliding_surface_weights(const double lam[CTL_P], double w[CTL_N][CTL_P])
{
    int m, i;
    for (m = 0; m < CTL_N; ++m)
        for (i = 0; i < CTL_P; ++i)
            w[m][i] = binomial(CTL_N - 1, CTL_N - 1 - m) * int_power(lam[i], CTL_N - 1 - m);
}

/* Controller.__init__ */
void controller_init(Controller *c, const ControllerParams *params)
{
    double row_theta0[CTL_N_ROWS];
    int i, j;
    memset(c, 0, sizeof *c);
    c->params = *params;
    for (i = 0; i < CTL_P; ++i) {
        c->reaching.alpha[i] = params->alpha[i];
        c->reaching.beta[i] = params->beta[i];
        c->reaching.mu[i] = params->mu[i];
        c->inv_s_radius[i] = 1.0 / params->s_radius[i];
    }
    for (i = 0; i < CTL_P; ++i) {
        /* Controller.__init__: self._phi (zero for the sign law), self._g_diag_sign */
        c->phi[i] = CTL_REACHING == CTL_REACHING_SIGN ? 0.0 : params->phi[i];
        c->g_diag_sign[i] = params->g_hat0[i * CTL_K + i] > 0.0 ? 1.0 : -1.0;
    }
    sliding_surface_weights(params->lam, c->s_weight);
    /* bank rows: F (p), G (p k), then a[1..p], b[1..p] */
    for (i = 0; i < CTL_N_ROWS; ++i)
        row_theta0[i] = 0.0;
    for (i = 0; i < CTL_P; ++i) {
        c->neg_gamma[i] = -params->gamma_f[i];
        for (j = 0; j < CTL_K; ++j) {
            c->neg_gamma[CTL_P + i * CTL_K + j] = -params->gamma_g[i * CTL_K + j];
            row_theta0[CTL_P + i * CTL_K + j] = params->g_hat0[i * CTL_K + j];
        }
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
        c->neg_gamma[CTL_P + CTL_P * CTL_K + i] = -params->gamma_a[i];
        c->neg_gamma[CTL_P + CTL_P * CTL_K + CTL_P + i] = -params->gamma_b[i];
        row_theta0[CTL_P + CTL_P * CTL_K + i] = -params->gain_a0[i] + 0.0;
#endif
    }
    bank_init(&c->bank, params->state_radius, row_theta0);
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
    /* FuzzySuperTwisting.systems: rule j of b[i] starts at -gain_b0_i c_j, c_j the centre of
     * set j on [-1, 1], the universe of the gain systems' input s_i / s_radius_i */
    for (i = 0; i < CTL_P; ++i)
        for (j = 0; j < CTL_N_SETS; ++j)
            c->bank.theta0[BANK_SYS_THETA0[2 + CTL_P + i] + j] =
                -params->gain_b0[i] * c->bank.part[CTL_NP + i].centers[j] + 0.0;
#endif
    controller_reset(c);
}

/* Controller.reset */
void controller_reset(Controller *c)
{
    int s, i;
    memcpy(c->theta, c->bank.theta0, sizeof c->theta);
    memset(c->rate, 0, sizeof c->rate);
    c->has_t = 0;
    c->t = 0.0;
    c->steps = 0.0;
    memset(c->z, 0, sizeof c->z);
    memset(c->sign_s, 0, sizeof c->sign_s);
    memset(c->vel0, 0, sizeof c->vel0);
    memset(c->vel1, 0, sizeof c->vel1);
    memset(c->x_prev, 0, sizeof c->x_prev);
    memset(c->err_f, 0, sizeof c->err_f);
    memset(c->u, 0, sizeof c->u);
    memset(c->s, 0, sizeof c->s);
    memset(c->e, 0, sizeof c->e);
    for (s = 0; s < CTL_N_SYS; ++s)
        for (i = 0; i < BANK_SYS_ROWS[s]; ++i)
            c->y[BANK_SYS_ROW0[s] + i] =
                c->bank.theta0[BANK_SYS_THETA0[s] + i * BANK_SYS_RULES[s]];
    reaching_gains(&c->reaching, c->s, c->y + CTL_P + CTL_P * CTL_K, c->gain_a, c->gain_b);
    c->sigma_min = sigma_min_of(c->params.g_hat0);
    c->clipped_count = 0;
    c->bank.has_mask = 0;
}

/* --- the control step ---------------------------------------------------------------------- */

/* Controller._estimate_velocity (n = 2): the estimator's new state (vel0, vel1) and xv = x
 * with its velocity part replaced. First step: Levant starts at z0 = x, z1 = 0, the low-pass
 * at the measured x'; later steps advance over the elapsed dt (Levant's Euler step uses the
 * previous sample, the low-pass the current measured x'). */
static void estimate_velocity(const Controller *c, double dt, const double x[CTL_NP],
                              double vel0[CTL_P], double vel1[CTL_P], double xv[CTL_NP])
{
    int i;
    for (i = 0; i < CTL_NP; ++i)
        xv[i] = x[i];
#if CTL_N == 2
    for (i = 0; i < CTL_P; ++i) {
        if (c->params.velocity == CTL_VELOCITY_LEVANT) {
            if (!c->has_t) {
                vel0[i] = x[i];
                vel1[i] = 0.0;
            } else {
                vel0[i] = c->vel0[i];
                vel1[i] = c->vel1[i];
                levant_step(&vel0[i], &vel1[i], c->x_prev[i], c->params.diff_lipschitz, dt);
            }
        } else { /* lowpass */
            vel0[i] = 0.0;
            vel1[i] = !c->has_t ? x[CTL_P + i]
                                : lowpass_step(c->vel1[i], x[CTL_P + i], c->params.vel_tau, dt);
        }
        xv[CTL_P + i] = vel1[i];
    }
#else
    (void)c;
    (void)dt;
    for (i = 0; i < CTL_P; ++i)
        vel0[i] = vel1[i] = 0.0; /* velocity != measured needs n = 2 (config validation) */
#endif
}

static const char *const QUANTITY_NAMES[CTL_Q_COUNT] = {
    "theta", "rate", "y", "z", "u", "s", "e", "gain_a", "gain_b", "sigma_min",
    "velocity estimate z0", "velocity estimate x'", "filtered error"};

const char *controller_quantity_name(int quantity)
{
    return quantity >= 0 && quantity < CTL_Q_COUNT ? QUANTITY_NAMES[quantity] : "?";
}

/* The first non-finite entry of a[0..n) (-1: all finite). A sum of the values is finite when
 * every value is (a NaN or an infinity makes it NaN or infinite); only a sum that is not (a
 * non-finite value, or finite values overflowing) needs the scan. Four sums keep it short. */
static int first_non_finite(const double *a, int n)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0, sum;
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        s0 += a[i];
        s1 += a[i + 1];
        s2 += a[i + 2];
        s3 += a[i + 3];
    }
    for (; i < n; ++i)
        s0 += a[i];
    sum = (s0 + s1) + (s2 + s3);
    if (sum - sum == 0.0)
        return -1;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i]))
            return i;
    return -1;
}

/* The health of a step before it is committed (an OK step leaves every learned quantity and
 * every output finite): 0, or 1 with *failure naming the first non-finite quantity. */
static int step_unhealthy(const Controller *c, const double z[CTL_P], const double u[CTL_K],
                          const double s[CTL_P], const double err[CTL_NP],
                          const double ga[CTL_P], const double gb[CTL_P], double sigma_min,
                          const double vel0[CTL_P], const double vel1[CTL_P],
                          ControllerFailure *failure)
{
    const struct {
        const double *a;
        int n;
    } q[CTL_Q_COUNT] = {{c->theta_next, CTL_L}, {c->rate_next, CTL_L}, {c->y_next, CTL_N_ROWS},
                        {z, CTL_P}, {u, CTL_K}, {s, CTL_P}, {err, CTL_P}, {ga, CTL_P},
                        {gb, CTL_P}, {&sigma_min, 1}, {vel0, CTL_P}, {vel1, CTL_P},
                        {err, CTL_NP}};
    int k, i;
    for (k = 0; k < CTL_Q_COUNT; ++k) {
        i = first_non_finite(q[k].a, q[k].n);
        if (i >= 0) {
            failure->index = k * CTL_Q_STRIDE + i;
            failure->value = q[k].a[i];
            return 1;
        }
    }
    if (!(sigma_min >= 0.0)) {
        failure->index = CTL_Q_SIGMA_MIN * CTL_Q_STRIDE;
        failure->value = sigma_min;
        return 1;
    }
    return 0;
}

/* Controller.step_values (eqs 7, 8, 11/23, 13, 24). */
ControllerStatus controller_step(Controller *c, double t, const double x_in[CTL_NP],
                                 const double ref[CTL_N_REF], ControllerFailure *failure)
{
    double dt, err[CTL_NP], s[CTL_P], delta[CTL_P], s_adapt[CTL_P], z[CTL_P];
    double x[CTL_NP], vel0[CTL_P] = {0.0}, vel1[CTL_P] = {0.0};
    const int estimate = c->params.velocity != CTL_VELOCITY_MEASURED;
    const double leakage = c->params.leakage;
    double v[CTL_N_BANK_INPUTS], u_st[CTL_P], rhs[CTL_P], u[CTL_K], sigma_min;
    double factor[CTL_N_ROWS], gain_a[CTL_P], gain_b[CTL_P];
    int i, j, m, e, sys, clipped;

    /* non-finite inputs (Controller._first_non_finite) */
    if (!isfinite(t)) {
        failure->index = -1;
        failure->value = t;
        return CTL_ON_INVALID_HOLD ? CTL_HELD : CTL_BAD_INPUT;
    }
    for (i = 0; i < CTL_NP + CTL_N_REF; ++i) {
        const double val = i < CTL_NP ? x_in[i] : ref[i - CTL_NP];
        if (!isfinite(val)) {
            failure->index = i;
            failure->value = val;
            return CTL_ON_INVALID_HOLD ? CTL_HELD : CTL_BAD_INPUT;
        }
    }
    dt = c->has_t ? t - c->t : 0.0;
    if (dt < 0.0) {
        failure->index = -1;
        failure->value = c->t;
        return CTL_BAD_TIME;
    }
    if (estimate) {
        estimate_velocity(c, dt, x_in, vel0, vel1, x);
    } else {
        for (i = 0; i < CTL_NP; ++i)
            x[i] = x_in[i];
    }

    /* forward Euler over the elapsed period, into scratch (committed only on success) */
    for (e = 0; e < CTL_L; ++e) {
        double th = c->theta[e] + dt * c->rate[e];
#if CTL_HAS_THETA_BOUND
        th = th < -CTL_THETA_BOUND ? -CTL_THETA_BOUND : th;
        th = th > CTL_THETA_BOUND ? CTL_THETA_BOUND : th;
#endif
        c->theta_next[e] = th;
    }
    if (c->params.g_floor > 0.0)
        project_g_hat(c->theta_next + BANK_SYS_THETA0[1], BANK_SYS_RULES[1], c->g_diag_sign,
                      c->params.g_floor);
    for (i = 0; i < CTL_P; ++i)
        z[i] = c->z[i] + dt * c->sign_s[i];

    /* e^(m)_i = x_d^(m)_i - x^(m)_i; s (eq. 7) and delta (eq. 8) */
    for (i = 0; i < CTL_NP; ++i)
        err[i] = ref[i] - x[i];
    if (c->params.err_tau > 0.0 && c->has_t) /* the error low-pass starts at e(t_0) */
        for (i = 0; i < CTL_NP; ++i)
            err[i] = lowpass_step(c->err_f[i], err[i], c->params.err_tau, dt);
    for (i = 0; i < CTL_P; ++i) {
        double acc = 0.0;
        for (m = 0; m < CTL_N; ++m)
            acc += c->s_weight[m][i] * err[m * CTL_P + i];
        s[i] = acc;
        acc = 0.0;
        for (m = 1; m < CTL_N; ++m)
            acc += c->s_weight[m - 1][i] * err[m * CTL_P + i];
        delta[i] = acc;
#if CTL_DEAD_ZONE_ON
        s_adapt[i] = fabs(s[i]) < CTL_DEAD_ZONE ? 0.0 : s[i];
#else
        s_adapt[i] = s[i];
#endif
    }

    /* the fuzzy bank at [x - c, (s - c_s) / s_radius] (eqs 3, 4, 6, 21), in numpy's order:
     * xi - ci, (si - ci) * (1 / ri); with zero centres bit-identical to [x, s / s_radius]
     * (x - 0.0 == x, -0.0 included), the universes [-r, r] of the paper */
    for (i = 0; i < CTL_NP; ++i)
        v[i] = x[i] - c->params.state_centre[i];
    for (i = 0; i < CTL_P; ++i)
        v[CTL_NP + i] = (s[i] - c->params.s_centre[i]) * c->inv_s_radius[i];
    if (bank_evaluate(&c->bank, v, c->theta_next, c->y_next, c->xi, &clipped) != 0) {
        failure->index = -1;
        failure->value = 0.0;
        return CTL_BAD_FIRING;
    }

    /* u = G-hat^+ (x_d^(n) - F-hat + delta - u_ST) (eqs 11, 23, 34, 35) */
    reaching_evaluate(&c->reaching, s, z, c->y_next + CTL_P + CTL_P * CTL_K, s_adapt, u_st,
                      factor + CTL_P + CTL_P * CTL_K);
    for (i = 0; i < CTL_P; ++i)
        rhs[i] = ref[CTL_NP + i] - c->y_next[i] + delta[i] - u_st[i];
    pinv_apply(c->y_next + CTL_P, rhs, u, &sigma_min);
#if CTL_HAS_U_MAX
    for (j = 0; j < CTL_K; ++j) {
        u[j] = u[j] > CTL_U_MAX ? CTL_U_MAX : u[j];
        u[j] = u[j] < -CTL_U_MAX ? -CTL_U_MAX : u[j];
    }
#endif
    for (j = 0; j < CTL_K; ++j) {
        if (!isfinite(u[j])) {
            failure->index = j;
            failure->value = sigma_min;
            return CTL_BAD_CONTROL;
        }
    }

    /* rates of eq. 13 (F: -gamma_f s_i xi; G: -gamma_g s_i u_j xi) and of the reaching law
     * (eq. 24), applied over the next period */
    for (i = 0; i < CTL_P; ++i) {
        factor[i] = s_adapt[i];
        for (j = 0; j < CTL_K; ++j)
            factor[CTL_P + i * CTL_K + j] = s_adapt[i] * u[j];
    }
    for (sys = 0; sys < CTL_N_SYS; ++sys) {
        const int mr = BANK_SYS_RULES[sys];
        int r;
        for (r = 0; r < BANK_SYS_ROWS[sys]; ++r) {
            const int row = BANK_SYS_ROW0[sys] + r;
            const int off = BANK_SYS_THETA0[sys] + r * mr;
            const double g = c->neg_gamma[row] * factor[row];
            const double *restrict xi = c->xi + off;
            double *restrict rate = c->rate_next + off;
            for (j = 0; j + 2 <= mr; j += 2) { /* in pairs: the -O2 vectoriser takes them */
                rate[j] = g * xi[j];
                rate[j + 1] = g * xi[j + 1];
            }
            if (j < mr)
                rate[j] = g * xi[j];
        }
    }
    /* the sigma-modification (leakage): theta' -= leakage (theta - theta0), every system */
    if (leakage > 0.0)
        for (j = 0; j < CTL_L; ++j)
            c->rate_next[j] -= leakage * (c->theta_next[j] - c->bank.theta0[j]);

    /* the step's gains and its health, before anything is committed */
    reaching_gains(&c->reaching, s, c->y_next + CTL_P + CTL_P * CTL_K, gain_a, gain_b);
    if (step_unhealthy(c, z, u, s, err, gain_a, gain_b, sigma_min, vel0, vel1, failure))
        return CTL_BAD_STATE;

    /* commit */
    memcpy(c->theta, c->theta_next, sizeof c->theta);
    memcpy(c->rate, c->rate_next, sizeof c->rate);
    memcpy(c->y, c->y_next, sizeof c->y);
    z_integrand(s, c->phi, c->sign_s);
    if (c->params.err_tau > 0.0)
        memcpy(c->err_f, err, sizeof c->err_f);
    for (i = 0; i < CTL_P; ++i) {
        c->z[i] = z[i];
        c->s[i] = s[i];
        c->e[i] = err[i];
        if (estimate) {
            c->vel0[i] = vel0[i];
            c->vel1[i] = vel1[i];
            c->x_prev[i] = x[i];
        }
    }
    for (j = 0; j < CTL_K; ++j)
        c->u[j] = u[j];
    c->t = t;
    c->has_t = 1;
    c->steps += 1.0;
    c->sigma_min = sigma_min;
    c->clipped_count = clipped;
    memcpy(c->gain_a, gain_a, sizeof c->gain_a);
    memcpy(c->gain_b, gain_b, sizeof c->gain_b);
    return CTL_OK;
}
