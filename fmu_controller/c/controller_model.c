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
 *  - model_do_step reads the inputs, refuses a non-finite one (MODEL_DISCARD naming it; the
 *    learned parameters untouched), steps the controller at the (snapped) t and writes u, s, e,
 *    gain_a, gain_b, sigma_min_G and clipped_count (ControllerSlave._step).
 */
#include <math.h>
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
    int period_warned;     /* ControllerSlave._period_warned */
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

/* A double as Python's repr writes it (shortest text that reads back; nan, inf, -inf). */
static void format_real(char *buf, size_t size, double x)
{
    int prec;
    if (isnan(x)) {
        snprintf(buf, size, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(buf, size, x > 0 ? "inf" : "-inf");
        return;
    }
    for (prec = 1; prec <= 17; ++prec) {
        snprintf(buf, size, "%.*g", prec, x);
        if (strtod(buf, NULL) == x)
            break;
    }
    if (strpbrk(buf, ".e") == NULL && strlen(buf) + 3 <= size)
        strcat(buf, ".0");
}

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

/* The second stage of the Python slave: ControllerConfig's validation (config._validate) of
 * what the slave's own checks let through; the learning rates must be > 0. */
static int check_positive_rates(const ModelValues *v, const ControllerParams *p,
                                const ModelLogger *logger)
{
    struct {
        int first, count;
        const double *values;
    } rates[4];
    int n = 0, r, i;
    char text[40];
    rates[n].first = R_gamma_f, rates[n].count = CTL_P, rates[n++].values = p->gamma_f;
    rates[n].first = R_gamma_g, rates[n].count = CTL_P * CTL_K, rates[n++].values = p->gamma_g;
#if CTL_REACHING == CTL_REACHING_FUZZY_SUPER_TWISTING
    rates[n].first = R_gamma_a, rates[n].count = CTL_P, rates[n++].values = p->gamma_a;
    rates[n].first = R_gamma_b, rates[n].count = CTL_P, rates[n++].values = p->gamma_b;
#endif
    (void)v;
    for (r = 0; r < n; ++r)
        for (i = 0; i < rates[r].count; ++i)
            if (!(rates[r].values[i] > 0.0)) {
                format_real(text, sizeof text, rates[r].values[i]);
                model_log(logger, MODEL_ERROR,
                          "initialization failed: parameters rejected by the controller: "
                          "parameter %s = %s is out of range: must be > 0",
                          real_name(rates[r].first + i), text);
                return 1;
            }
    return 0;
}

/* ControllerSlave._config_from_parameters (lambda > 0, gamma_f, gamma_g, gamma_a, gamma_b,
 * alpha, beta, mu >= 0, G_hat0 finite, universe radii > 0, in this order), then the
 * ControllerConfig validation (the learning rates > 0). */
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
    if (read_parameters(v, R_G_hat0, CTL_P * CTL_K, NEED_FINITE, p->g_hat0, logger))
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
    return check_positive_rates(v, p, logger);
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
    case CTL_BAD_CONTROL:
        format_real(b, sizeof b, failure.value);
        model_log(logger, MODEL_DISCARD, "t = %s: controller step failed: u: the control %s "
                  "is not finite; G-hat sigma_min = %s", a, U_NAMES[failure.index], b);
        return MODEL_DISCARD;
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
