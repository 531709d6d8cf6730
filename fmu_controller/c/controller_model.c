/* controller_model.c - the controller FMUs' model file (fmu_export/c/model.h): maps the FMI
 * variables of the pythonfmu controller FMU of the same name (fmu_slaves.py, ControllerSlave)
 * onto the native controller (controller.h). Behaviour as the Python slave:
 *  - model_initialize checks every parameter (sample_period first, as
 *    ControllerSlave._initialize, then ControllerSlave._config_from_parameters and the
 *    ControllerConfig validation: the same ranges in the same order), MODEL_ERROR naming the
 *    variable and the value;
 *  - the universe centres (q_centre/dq_centre or state_centre, s_centre) move the fuzzy
 *    inputs as the numpy controller does: the bank sees x - c and (s - c_s) / r_s;
 *  - the first step whose host communication step differs from sample_period by more than
 *    1e-6 sample_period logs the Python slave's warning once (ControllerSlave._check_period:
 *    status warning, category logStatusWarning, also on stderr; the message without the
 *    "<class> instance '<name>': " prefix, which the glue's logger adds as the instance name,
 *    as for every message of the native FMUs);
 *  - the options beyond the paper (phi[i], g_floor, the FMI String velocity, vel_tau,
 *    diff_lipschitz, err_tau, leakage) are read and checked as fmu_slaves._option_changes does; a parameter
 *    that fmu_controller.inert marks as without effect in the configuration and that is set
 *    away from its start value is logged as a warning (status OK), as the Python slave does;
 *  - model_do_step reads the inputs, refuses a non-finite one (MODEL_DISCARD naming it; the
 *    learned parameters untouched), steps the controller at the (snapped) t and writes u, s, e,
 *    gain_a, gain_b, sigma_min_G and clipped_count (ControllerSlave._step).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "model.h"

#if !CTL_HAS_INTERFACE
#error "controller_config.h has no FMI interface: render it with an interface"
#endif

/* ControllerSlave._check_period's tolerance, relative to sample_period */
#define SAMPLE_PERIOD_TOLERANCE 1e-6

typedef struct {
    Controller ctl;
    double t0;             /* the start time (the grid origin of ControllerSlave.grid_time) */
    double h0;             /* the first step size the model saw (0: none yet) */
    double sample_period;  /* the parameter, checked at initialization */
    int64_t period_warned; /* ControllerSlave._period_warned (8 bytes: no padding at the end
                            * of the block, which a forged state could fill unchecked) */
} ControllerModel;

static const int X_INDEX[CTL_NP] = CTL_X_INDEX;
static const char *const X_NAMES[CTL_NP] = CTL_X_NAMES;
static const int REF_INDEX[CTL_N_REF] = CTL_REF_INDEX;
static const char *const REF_NAMES[CTL_N_REF] = CTL_REF_NAMES;
static const int U_INDEX[CTL_K] = CTL_U_INDEX;
static const char *const U_NAMES[CTL_K] = CTL_U_NAMES;

size_t model_data_size(void)
{
    return sizeof(ControllerModel);
}

/* the one formatter of reals in messages (model_common.c) */
#define format_real model_format_real

/* The FMI name of the Real variable at `index` (the generated table). */
static const char *real_name(int index)
{
    int i;
    for (i = 0; i < MODEL_N_VARIABLES; ++i)
        if (MODEL_VARIABLES[i].type == MODEL_REAL && MODEL_VARIABLES[i].index == index)
            return MODEL_VARIABLES[i].name;
    return "?";
}

enum { NEED_POSITIVE, NEED_NONNEGATIVE, NEED_FINITE };

/* One parameter: copy it to *out, or log "parameter NAME = VALUE ..." and return 1. */
static int read_parameter(const ModelValues *values, int index, int need, double *out,
                          const ModelLogger *logger)
{
    const double x = values->real[index];
    char text[40];
    int ok = isfinite(x);
    if (need == NEED_POSITIVE)
        ok = ok && x > 0.0;
    else if (need == NEED_NONNEGATIVE)
        ok = ok && x >= 0.0;
    if (ok) {
        *out = x;
        return 0;
    }
    format_real(text, sizeof text, x);
    if (need == NEED_FINITE)
        model_log(logger, MODEL_ERROR, "initialization failed: parameter %s = %s is not finite",
                  real_name(index), text);
    else
        model_log(logger, MODEL_ERROR,
                  "initialization failed: parameter %s = %s is out of range: must be finite "
                  "and %s", real_name(index), text, need == NEED_POSITIVE ? "> 0" : ">= 0");
    return 1;
}

static int read_parameters(const ModelValues *values, int first, int count, int need,
                           double *out, const ModelLogger *logger)
{
    int i;
    for (i = 0; i < count; ++i)
        if (read_parameter(values, first + i, need, &out[i], logger))
            return 1;
    return 0;
}

/* fmu_slaves._option_changes: phi[i] >= 0 (not for the sign law), g_floor >= 0, velocity
 * one of config.VELOCITY_SOURCES (an FMI String), vel_tau > 0, diff_lipschitz > 0,
 * err_tau >= 0, leakage >= 0, gain_a0, gain_b0 >= 0 (IT2-AFSTC). */
static int option_parameters(const ModelValues *v, ControllerParams *p,
                             const ModelLogger *logger)
{
    static const char *const velocity_names[CTL_N_VELOCITY] = CTL_VELOCITY_NAMES;
    const char *vel = v->string[S_velocity];
    int i;
#if CTL_REACHING != CTL_REACHING_SIGN
    if (read_parameters(v, R_phi, CTL_P, NEED_NONNEGATIVE, p->phi, logger))
        return 1;
#endif
    if (read_parameter(v, R_g_floor, NEED_NONNEGATIVE, &p->g_floor, logger))
        return 1;
    p->velocity = -1;
    for (i = 0; i < CTL_N_VELOCITY; ++i)
        if (strcmp(vel, velocity_names[i]) == 0)
            p->velocity = i;
    if (p->velocity < 0) {
        model_log(logger, MODEL_ERROR, "initialization failed: parameter velocity = '%s' is "
                  "out of range: must be one of %s", vel, CTL_VELOCITY_CHOICES);
        return 1;
    }
    return read_parameter(v, R_vel_tau, NEED_POSITIVE, &p->vel_tau, logger) ||
           read_parameter(v, R_diff_lipschitz, NEED_POSITIVE, &p->diff_lipschitz, logger) ||
           read_parameter(v, R_err_tau, NEED_NONNEGATIVE, &p->err_tau, logger) ||
           read_parameter(v, R_leakage, NEED_NONNEGATIVE, &p->leakage, logger)
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
           || read_parameters(v, R_gain_a0, CTL_P, NEED_NONNEGATIVE, p->gain_a0, logger)
           || read_parameters(v, R_gain_b0, CTL_P, NEED_NONNEGATIVE, p->gain_b0, logger)
#endif
           ;
}

/* ControllerConfig's validation of the options (config._validate): the projection keeps the
 * sign of G-hat(0)'s diagonal, so it needs a non-zero one; an estimated x' needs n = 2. */
static int check_options(const ControllerParams *p, const ModelLogger *logger)
{
    int i;
    if (p->g_floor > 0.0)
        for (i = 0; i < CTL_P; ++i)
            if (p->g_hat0[i * CTL_K + i] == 0.0) {
                model_log(logger, MODEL_ERROR, "initialization failed: parameters rejected "
                          "by the controller: g_floor: a projection keeping the sign of "
                          "G-hat's diagonal needs a non-zero diagonal of g_hat0 "
                          "(parameter G_hat0[%d,%d] = 0.0)", i + 1, i + 1);
                return 1;
            }
    if (p->velocity != CTL_VELOCITY_MEASURED && CTL_N != 2) {
        model_log(logger, MODEL_ERROR, "initialization failed: parameters rejected by the "
                  "controller: velocity: an estimated x' needs n = 2, got n=%d", CTL_N);
        return 1;
    }
    return 0;
}

/* fmu_controller.inert.inert_parameters, from the tables native_config renders from it: the
 * base set of the velocity source plus, per output whose integral gain (gamma_a or alpha) is
 * zero, what that adds. Every inert Real parameter set away from its start value is logged as
 * a warning (ControllerSlave._warn_inert); the status stays OK. */
static void warn_inert(const ModelValues *v, const ControllerParams *p,
                       const ModelLogger *logger)
{
#if CTL_N_INERT > 0
    static const char *const names[CTL_N_INERT] = CTL_INERT_NAMES;
    static const unsigned char base[CTL_N_VELOCITY][CTL_N_INERT] = CTL_INERT_BASE;
    static const unsigned char if_zero[CTL_N_VELOCITY][CTL_P][CTL_N_INERT] = CTL_INERT_IF_ZERO;
    unsigned char inert[CTL_N_INERT];
    char text[40];
    int i, j, k;
    for (j = 0; j < CTL_N_INERT; ++j)
        inert[j] = base[p->velocity][j];
    for (i = 0; i < CTL_P; ++i) {
#if CTL_INTEGRAL_GAIN == 1
        const int zero = p->gamma_a[i] == 0.0 && p->gain_a0[i] == 0.0;
#elif CTL_INTEGRAL_GAIN == 2
        const int zero = p->alpha[i] == 0.0;
#else
        const int zero = 0;
#endif
        for (j = 0; j < CTL_N_INERT; ++j)
            inert[j] = inert[j] || (zero && if_zero[p->velocity][i][j]);
    }
    for (k = 0; k < MODEL_N_VARIABLES; ++k) {
        const ModelVariable *var = &MODEL_VARIABLES[k];
        if (var->type != MODEL_REAL || var->causality != MODEL_PARAMETER ||
            v->real[var->index] == MODEL_REAL_START[var->index])
            continue;
        for (j = 0; j < CTL_N_INERT; ++j)
            if (inert[j] && strcmp(var->name, names[j]) == 0) {
                format_real(text, sizeof text, v->real[var->index]);
                model_warn(logger, "parameter %s = %s has no effect in this configuration "
                           "(fmu_controller.inert); it is ignored", var->name, text);
            }
    }
#else
    (void)v;
    (void)p;
    (void)logger;
#endif
}

/* ControllerSlave._config_from_parameters (lambda > 0, gamma_f, gamma_g, gamma_a, gamma_b,
 * alpha, beta, mu >= 0, G_hat0 finite, the options, universe radii > 0, in this order), then
 * the ControllerConfig validation of the options; a zero learning rate means "do not adapt",
 * as in ControllerConfig's validation. */
static int parameters_from_values(const ModelValues *v, ControllerParams *p,
                                  const ModelLogger *logger)
{
    int i;
    memset(p, 0, sizeof *p);
    if (read_parameters(v, R_lambda, CTL_P, NEED_POSITIVE, p->lam, logger) ||
        read_parameters(v, R_gamma_f, CTL_P, NEED_NONNEGATIVE, p->gamma_f, logger) ||
        read_parameters(v, R_gamma_g, CTL_P * CTL_K, NEED_NONNEGATIVE, p->gamma_g, logger))
        return 1;
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
    if (read_parameters(v, R_gamma_a, CTL_P, NEED_NONNEGATIVE, p->gamma_a, logger) ||
        read_parameters(v, R_gamma_b, CTL_P, NEED_NONNEGATIVE, p->gamma_b, logger))
        return 1;
#elif CTL_REACHING == CTL_REACHING_SUPER_TWISTING
    if (read_parameters(v, R_alpha, CTL_P, NEED_NONNEGATIVE, p->alpha, logger) ||
        read_parameters(v, R_beta, CTL_P, NEED_NONNEGATIVE, p->beta, logger))
        return 1;
#else
    if (read_parameters(v, R_mu, CTL_P, NEED_NONNEGATIVE, p->mu, logger))
        return 1;
#endif
    if (read_parameters(v, R_G_hat0, CTL_P * CTL_K, NEED_FINITE, p->g_hat0, logger) ||
        option_parameters(v, p, logger))
        return 1;
#if CTL_RANGES_ARM
    {
        double qr, dqr, sr;
        if (read_parameter(v, R_q_range, NEED_POSITIVE, &qr, logger) ||
            read_parameter(v, R_dq_range, NEED_POSITIVE, &dqr, logger) ||
            read_parameter(v, R_s_range, NEED_POSITIVE, &sr, logger))
            return 1;
        for (i = 0; i < CTL_P; ++i) {
            p->state_radius[i] = qr;
            p->state_radius[CTL_P + i] = dqr;
            p->s_radius[i] = sr;
        }
    }
#else
    if (read_parameters(v, R_state_range, CTL_NP, NEED_POSITIVE, p->state_radius, logger) ||
        read_parameters(v, R_s_range, CTL_P, NEED_POSITIVE, p->s_radius, logger))
        return 1;
    (void)i;
#endif
    /* the centres (finite; ControllerSlave._centre_names order: the state, then s) */
#if CTL_RANGES_ARM
    if (read_parameters(v, R_q_centre, CTL_P, NEED_FINITE, p->state_centre, logger) ||
        read_parameters(v, R_dq_centre, CTL_P, NEED_FINITE, p->state_centre + CTL_P, logger))
        return 1;
#else
    if (read_parameters(v, R_state_centre, CTL_NP, NEED_FINITE, p->state_centre, logger))
        return 1;
#endif
    if (read_parameters(v, R_s_centre, CTL_P, NEED_FINITE, p->s_centre, logger))
        return 1;
    return check_options(p, logger);
}

/* ControllerSlave._initialize: the controller from the parameters (outputs keep their start
 * values until the first step, as the Python slave's). */
ModelStatus model_initialize(void *data, ModelValues *values, double start_time,
                             const ModelLogger *logger)
{
    ControllerModel *m = (ControllerModel *)data;
    ControllerParams params;
    if (read_parameter(values, R_sample_period, NEED_POSITIVE, &m->sample_period, logger) ||
        parameters_from_values(values, &params, logger))
        return MODEL_ERROR;
    warn_inert(values, &params, logger);
    controller_init(&m->ctl, &params);
    m->t0 = start_time;
    m->h0 = 0.0;
    m->period_warned = 0;
    return MODEL_OK;
}

/* ControllerSlave._check_period: warn once when the host's step is not sample_period. */
static void check_period(ControllerModel *m, double host_h, const ModelLogger *logger)
{
    char a[40], b[40];
    if (m->period_warned || fabs(host_h - m->sample_period) <=
                                SAMPLE_PERIOD_TOLERANCE * m->sample_period)
        return;
    m->period_warned = 1;
    format_real(a, sizeof a, host_h);
    format_real(b, sizeof b, m->sample_period);
    model_warn(logger, "the communication step %s s differs from sample_period = %s s; the "
               "control law runs at the communication step (with fmpy's simulate_fmu pass "
               "output_interval=%s)", a, b, b);
}

/* ControllerSlave.grid_time(t, h): t as the grid point t0 + k h0 it stands for (the glue
 * snaps a step only when both of its ends are grid points; the Python slave's controller
 * snaps its t alone, so this model does it again for a step that ends off the grid). */
static double grid_time(ControllerModel *m, double t, double h)
{
    if (!(m->h0 > 0.0))
        m->h0 = h;
    return model_grid_time(t, m->t0, m->h0);
}

static ModelStatus refuse_unhealthy_step(const ControllerModel *m,
                                         const ControllerFailure *failure, double t, double tg,
                                         const double x[CTL_NP], const double ref[CTL_N_REF],
                                         const ModelLogger *logger);

/* ControllerSlave._step */
ModelStatus model_do_step(void *data, ModelValues *values, double t, double h,
                          double host_h, const ModelLogger *logger)
{
    ControllerModel *m = (ControllerModel *)data;
    Controller *c = &m->ctl;
    double x[CTL_NP], ref[CTL_N_REF], tg;
    char a[40], b[40], g[40];
    ControllerFailure failure = {0, 0.0};
    ControllerStatus st;
    int i;
    for (i = 0; i < CTL_NP; ++i)
        x[i] = values->real[X_INDEX[i]];
    for (i = 0; i < CTL_N_REF; ++i)
        ref[i] = values->real[REF_INDEX[i]];
    for (i = 0; i < CTL_NP + CTL_N_REF; ++i) {
        const double val = i < CTL_NP ? x[i] : ref[i - CTL_NP];
        if (!isfinite(val)) {
            format_real(a, sizeof a, t);
            format_real(b, sizeof b, val);
            model_log(logger, MODEL_DISCARD, "t = %s: input %s = %s is not finite", a,
                      i < CTL_NP ? X_NAMES[i] : REF_NAMES[i - CTL_NP], b);
            return MODEL_DISCARD;
        }
    }
    check_period(m, host_h, logger);
    tg = grid_time(m, t, h);
    st = controller_step(c, tg, x, ref, &failure);
    if (st != CTL_OK) /* the messages' time, formatted only for a message (it costs more than
                       * the step) */
        format_real(a, sizeof a, t);
    switch (st) {
    case CTL_OK:
        break;
    case CTL_BAD_TIME:
        format_real(b, sizeof b, failure.value);
        format_real(g, sizeof g, tg);
        model_log(logger, MODEL_DISCARD, "t = %s: controller step failed: t: expected t >= %s "
                  "(the last step), got %s", a, b, g);
        return MODEL_DISCARD;
    case CTL_BAD_CONTROL: /* named with the input that drove it (issue 21) */
        failure.index = CTL_Q_U * CTL_Q_STRIDE + failure.index;
        failure.value = NAN;
        return refuse_unhealthy_step(m, &failure, t, tg, x, ref, logger);
    case CTL_BAD_STATE:
        return refuse_unhealthy_step(m, &failure, t, tg, x, ref, logger);
    case CTL_BAD_FIRING:
        model_log(logger, MODEL_DISCARD, "t = %s: controller step failed: type reduction met "
                  "a zero firing sum", a);
        return MODEL_DISCARD;
    default: /* CTL_HELD, CTL_BAD_INPUT: the inputs were checked above */
        model_log(logger, MODEL_DISCARD, "t = %s: controller step failed: t: expected a "
                  "finite value", a);
        return MODEL_DISCARD;
    }
    for (i = 0; i < CTL_K; ++i)
        values->real[U_INDEX[i]] = c->u[i];
    for (i = 0; i < CTL_P; ++i) {
        values->real[R_s + i] = c->s[i];
        values->real[R_e + i] = c->e[i];
        values->real[R_gain_a + i] = c->gain_a[i];
        values->real[R_gain_b + i] = c->gain_b[i];
    }
    values->real[R_sigma_min_G] = c->sigma_min;
    values->integer[I_clipped_count] = c->clipped_count;
    return MODEL_OK;
}

/* ---- health and state validation (issue 21: an OK step is healthy, a state is a state of
 * this FMU or it is refused) ------------------------------------------------------------ */

/* A step whose learned quantities would leave the finite numbers (CTL_BAD_STATE): discarded
 * before anything is committed, naming the quantity, the largest input and the elapsed time
 * that drove it there. */
static ModelStatus refuse_unhealthy_step(const ControllerModel *m,
                                         const ControllerFailure *failure, double t, double tg,
                                         const double x[CTL_NP], const double ref[CTL_N_REF],
                                         const ModelLogger *logger)
{
    char a[40], b[40], c[40], d[40];
    const int quantity = failure->index / CTL_Q_STRIDE, element = failure->index % CTL_Q_STRIDE;
    int i, big = 0;
    double big_val = x[0];
    for (i = 1; i < CTL_NP + CTL_N_REF; ++i) {
        const double v = i < CTL_NP ? x[i] : ref[i - CTL_NP];
        if (fabs(v) > fabs(big_val)) {
            big = i;
            big_val = v;
        }
    }
    format_real(a, sizeof a, t);
    format_real(b, sizeof b, failure->value);
    format_real(c, sizeof c, big_val);
    format_real(d, sizeof d, m->ctl.has_t ? tg - m->ctl.t : 0.0);
    model_log(logger, MODEL_DISCARD,
              "t = %s: step refused: %s[%d] of the controller would be %s (largest input %s = "
              "%s, elapsed time since the last step %s s); the state is kept as before the step",
              a, controller_quantity_name(quantity), element + 1, b,
              big < CTL_NP ? X_NAMES[big] : REF_NAMES[big - CTL_NP], c, d);
    return MODEL_DISCARD;
}

/* "state refused: FIELD = VALUE ..." */
static ModelStatus bad_field(const ModelLogger *logger, const char *field, int element,
                             double value, const char *why)
{
    char text[40];
    format_real(text, sizeof text, value);
    if (element >= 0)
        model_log(logger, MODEL_ERROR, "state refused: %s[%d] = %s %s", field, element + 1,
                  text, why);
    else
        model_log(logger, MODEL_ERROR, "state refused: %s = %s %s", field, text, why);
    return MODEL_ERROR;
}

/* every a[i] finite (and, with bound > 0, |a[i]| <= bound) */
static int check_finite_array(const ModelLogger *logger, const char *field, const double *a,
                              int n, double bound)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(a[i])) {
            bad_field(logger, field, i, a[i], "is not finite");
            return 1;
        }
        if (bound > 0.0 && fabs(a[i]) > bound) {
            bad_field(logger, field, i, a[i], "is beyond its bound");
            return 1;
        }
    }
    return 0;
}

static int same_bits(const void *a, const void *b, size_t n) { return memcmp(a, b, n) == 0; }

/* The learned state of a controller (Controller.get_state): finite, within its bounds, and
 * consistent with its own structure `fresh` (the controller its parameters build). */
static int check_learned(const Controller *c, const Controller *fresh, const ModelLogger *logger)
{
    double ga[CTL_P], gb[CTL_P], zero[CTL_P], utmp[CTL_K], integrand[CTL_P], smin;
    int i, uses = 0;
#if CTL_HAS_THETA_BOUND
    const double bound = CTL_THETA_BOUND;
#else
    const double bound = 0.0;
#endif
    if (check_finite_array(logger, "theta", c->theta, CTL_L, bound)
        || check_finite_array(logger, "rate", c->rate, CTL_L, 0.0)
        || check_finite_array(logger, "z", c->z, CTL_P, 0.0)
        || check_finite_array(logger, "u", c->u, CTL_K, 0.0)
        || check_finite_array(logger, "s", c->s, CTL_P, 0.0)
        || check_finite_array(logger, "e", c->e, CTL_P, 0.0)
        || check_finite_array(logger, "y", c->y, CTL_N_ROWS, 0.0)
        || check_finite_array(logger, "gain_a", c->gain_a, CTL_P, 0.0)
        || check_finite_array(logger, "gain_b", c->gain_b, CTL_P, 0.0)
        || check_finite_array(logger, "velocity estimate z0", c->vel0, CTL_P, 0.0)
        || check_finite_array(logger, "velocity estimate x'", c->vel1, CTL_P, 0.0)
        || check_finite_array(logger, "last measured x", c->x_prev, CTL_P, 0.0)
        || check_finite_array(logger, "filtered error", c->err_f, CTL_NP, 0.0))
        return 1;
    /* without the error low-pass (err_tau = 0) no step writes the filtered errors */
    if (!(c->params.err_tau > 0.0) && !same_bits(c->err_f, fresh->err_f, sizeof c->err_f)) {
        model_log(logger, MODEL_ERROR, "state refused: the filtered errors are not zero, "
                  "but err_tau = 0 (no error low-pass)");
        return 1;
    }
    /* what z integrates is that of the controller's s: sign(s), or sat(s / phi) inside a
     * boundary layer (the step commits both from the same s) */
    z_integrand(c->s, c->phi, integrand);
    for (i = 0; i < CTL_P; ++i)
        if (!same_bits(&c->sign_s[i], &integrand[i], sizeof integrand[i]))
            return bad_field(logger, "z's integrand sign(s) or sat(s/phi)", i, c->sign_s[i],
                             "is not that of the controller's s") != 0;
    if (!isfinite(c->t)) return bad_field(logger, "controller t", -1, c->t, "is not finite") != 0;
    if (c->has_t != 0 && c->has_t != 1)
        return bad_field(logger, "controller has_t", -1, c->has_t, "is not 0 or 1") != 0;
    if (!(isfinite(c->steps) && c->steps >= 0.0 && c->steps == floor(c->steps)))
        return bad_field(logger, "controller steps", -1, c->steps, "is not a count") != 0;
    for (i = 0; i < CTL_N_BANK_INPUTS; ++i) uses += fresh->bank.uses[i];
    if (c->clipped_count < 0 || c->clipped_count > uses)
        return bad_field(logger, "clipped_count", -1, c->clipped_count,
                         "is out of range") != 0;
    if (c->bank.has_mask != 0 && c->bank.has_mask != 1)
        return bad_field(logger, "KM warm start flag", -1, c->bank.has_mask, "is not 0 or 1") != 0;
    for (i = 0; i < 2 * CTL_L; ++i)
        if (c->bank.mask[i] > 1)
            return bad_field(logger, "KM warm start mask", i, c->bank.mask[i], "is not 0 or 1") != 0;
    if (!c->has_t) { /* no step yet: exactly the freshly built controller */
        if (!same_bits(c->theta, fresh->theta, sizeof c->theta)
            || !same_bits(c->rate, fresh->rate, sizeof c->rate) || c->steps != 0.0
            || !same_bits(c->y, fresh->y, sizeof c->y) || c->sigma_min != fresh->sigma_min) {
            model_log(logger, MODEL_ERROR, "state refused: a controller without a step differs "
                      "from the one its parameters build (theta, rate, y or sigma_min)");
            return 1;
        }
    }
    /* the published gains and sigma_min are those of the state's s and G-hat */
    reaching_gains(&fresh->reaching, c->s, c->y + CTL_P + CTL_P * CTL_K, ga, gb);
    if (!same_bits(ga, c->gain_a, sizeof ga) || !same_bits(gb, c->gain_b, sizeof gb)) {
        model_log(logger, MODEL_ERROR, "state refused: gain_a/gain_b differ from the gains of "
                  "the state's s and gain systems");
        return 1;
    }
    for (i = 0; i < CTL_P; ++i) zero[i] = 0.0;
    if (c->has_t) {
        pinv_apply(c->y + CTL_P, zero, utmp, &smin);
        if (!(smin == c->sigma_min))
            return bad_field(logger, "sigma_min_G", -1, c->sigma_min,
                             "is not the smallest singular value of the state's G-hat") != 0;
    }
    return 0;
}

/* model.h: the controller FMU's part of a state. The structure (lambda, rates, gains,
 * universes and centres, the fuzzy partitions, theta0, the sliding-surface weights) must be
 * bit for bit what model_initialize builds from the state's parameters (which pass its
 * checks); the learned quantities finite, in their bounds and consistent with it; the
 * outputs those of the controller. */
ModelStatus model_validate_state(const void *data, const ModelValues *values, int initialized,
                                 const ModelLogger *logger)
{
    const ControllerModel *m = (const ControllerModel *)data;
    const Controller *c = &m->ctl;
    ControllerModel fresh;
    int k;
    if (!initialized)
        return model_state_block_zero(data, sizeof(ControllerModel), "a controller", logger);
    if (!isfinite(m->t0)) return bad_field(logger, "start time", -1, m->t0, "is not finite");
    if (!(isfinite(m->h0) && m->h0 >= 0.0))
        return bad_field(logger, "first step size", -1, m->h0, "is not finite and >= 0");
    if (m->period_warned != 0 && m->period_warned != 1)
        return bad_field(logger, "period warning flag", -1, (double)m->period_warned,
                         "is not 0 or 1");
    /* the structure: rebuilt from the state's own parameters by model_initialize */
    if (model_state_rebuild(&fresh, sizeof fresh, values, m->t0, logger) != MODEL_OK)
        return MODEL_ERROR;
    if (!(m->sample_period == fresh.sample_period))
        return bad_field(logger, "sample_period (built)", -1, m->sample_period,
                         "differs from the parameter sample_period");
    if (!same_bits(c, &fresh.ctl, offsetof(Controller, bank))
        || !same_bits(c->bank.part, fresh.ctl.bank.part, sizeof c->bank.part)
        || !same_bits(c->bank.uses, fresh.ctl.bank.uses, sizeof c->bank.uses)
        || !same_bits(c->bank.theta0, fresh.ctl.bank.theta0, sizeof c->bank.theta0)) {
        model_log(logger, MODEL_ERROR, "state refused: the controller's structure (lambda, "
                  "rates, gains, universes, fuzzy partitions, theta0) is not the one its "
                  "parameters build");
        return MODEL_ERROR;
    }
    if (check_learned(c, &fresh.ctl, logger)) return MODEL_ERROR;
    if (c->has_t) { /* the outputs are the controller's */
        for (k = 0; k < CTL_K; ++k)
            if (!(values->real[U_INDEX[k]] == c->u[k]))
                return bad_field(logger, U_NAMES[k], -1, values->real[U_INDEX[k]],
                                 "differs from the controller's u");
        for (k = 0; k < CTL_P; ++k)
            if (!(values->real[R_s + k] == c->s[k] && values->real[R_e + k] == c->e[k]
                  && values->real[R_gain_a + k] == c->gain_a[k]
                  && values->real[R_gain_b + k] == c->gain_b[k])) {
                model_log(logger, MODEL_ERROR, "state refused: the outputs s, e, gain_a, "
                          "gain_b [%d] differ from the controller's", k + 1);
                return MODEL_ERROR;
            }
        if (!(values->real[R_sigma_min_G] == c->sigma_min)
            || values->integer[I_clipped_count] != c->clipped_count) {
            model_log(logger, MODEL_ERROR, "state refused: the outputs sigma_min_G and "
                      "clipped_count differ from the controller's");
            return MODEL_ERROR;
        }
    }
    return MODEL_OK;
}
