/* arm_model.c - the TwoLinkArm FMU's model file (model.h): mirrors the TwoLinkArm slave of
 * fmu_plant/fmu_slaves.py over arm.c (parameter checks in the same order with the same
 * messages, the start state published before the first step, one zero-order-hold advance per
 * communication step). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "arm.h"
#include "model.h"

/* A bound on the internal steps of one communication step (the run stays bounded): the
 * pythonfmu slave's fmu_plant.fmu_slaves.MAX_SUBSTEPS, and the declared range of substep
 * (MIN_SUBSTEP, MAX_SUBSTEP), one limit in both kinds and in the README. */
#define ARM_MAX_SUBSTEPS 100000L
#define ARM_MIN_SUBSTEP 1e-7
#define ARM_MAX_SUBSTEP 1.0

typedef struct {
    ArmConstants k;
    int integrator; /* ArmIntegrator */
    int pad_;
    double substep;
    double x[4];
    double t;
} ArmData;

static const int X_INDEX[4] = {R_q_1, R_q_2, R_dq_1, R_dq_2};
static const int X0_INDEX[4] = {R_q0_1, R_q0_2, R_dq0_1, R_dq0_2};
static const char *const X_NAMES[4] = {"q[1]", "q[2]", "dq[1]", "dq[2]"};
static const char *const X0_NAMES[4] = {"q0[1]", "q0[2]", "dq0[1]", "dq0[2]"};

size_t model_data_size(void) { return sizeof(ArmData); }

static void publish_start(ModelValues *v)
{
    int i;
    for (i = 0; i < 4; i++) v->real[X_INDEX[i]] = v->real[X0_INDEX[i]];
}

ModelStatus model_initialize(void *data, ModelValues *values, double start_time,
                             const ModelLogger *logger)
{
    ArmData *d = (ArmData *)data;
    const double *r = values->real;
    const char *integrator = values->string[S_integrator];
    ArmParams p;
    char text[32], message[512];
    int i;
    publish_start(values);
    for (i = 0; i < 4; i++)
        if (!isfinite(r[X0_INDEX[i]])) {
            model_format_real(text, sizeof text, r[X0_INDEX[i]]);
            model_log(logger, MODEL_ERROR, "initialization failed: parameter %s = %s is not "
                      "finite", X0_NAMES[i], text);
            return MODEL_ERROR;
        }
    if (!(isfinite(r[R_substep]) && r[R_substep] >= ARM_MIN_SUBSTEP
          && r[R_substep] <= ARM_MAX_SUBSTEP)) {
        model_format_real(text, sizeof text, r[R_substep]);
        model_log(logger, MODEL_ERROR, "initialization failed: parameter substep = %s is out "
                  "of range: must be in [%g, %g] s", text, ARM_MIN_SUBSTEP, ARM_MAX_SUBSTEP);
        return MODEL_ERROR;
    }
    if (strcmp(integrator, "dp5") == 0) {
        d->integrator = ARM_DP5;
    } else if (strcmp(integrator, "rk4") == 0) {
        d->integrator = ARM_RK4;
    } else {
        model_log(logger, MODEL_ERROR, "initialization failed: parameter integrator = '%s' is "
                  "out of range: must be one of ['dp5', 'rk4']", integrator);
        return MODEL_ERROR;
    }
    p.m1 = r[R_m1];
    p.m2 = r[R_m2];
    p.l1 = r[R_l1];
    p.l2 = r[R_l2];
    p.g = r[R_g];
    p.mass_variation = values->boolean[B_mass_variation];
    p.dm1 = r[R_dm1];
    p.dm2 = r[R_dm2];
    p.mass_freq = r[R_mass_freq];
    p.disturbance = values->boolean[B_disturbance];
    p.d_amp[0] = r[R_d_amp_1];
    p.d_amp[1] = r[R_d_amp_2];
    p.d_freq = r[R_d_freq];
    p.d_vel[0] = r[R_d_vel_1];
    p.d_vel[1] = r[R_d_vel_2];
    p.d_pos[0] = r[R_d_pos_1];
    p.d_pos[1] = r[R_d_pos_2];
    p.coriolis_paper = values->boolean[B_coriolis_paper];
    if (arm_params_check(&p, model_format_real, message, sizeof message)) {
        model_log(logger, MODEL_ERROR, "initialization failed: parameter out of range: %s",
                  message);
        return MODEL_ERROR;
    }
    arm_constants(&p, &d->k);
    d->substep = r[R_substep];
    for (i = 0; i < 4; i++) d->x[i] = r[X0_INDEX[i]];
    d->t = start_time;
    return MODEL_OK;
}

ModelStatus model_do_step(void *data, ModelValues *values, double t, double h, double host_h,
                          const ModelLogger *logger)
{
    ArmData *d = (ArmData *)data;
    const double u1 = values->real[R_u_1], u2 = values->real[R_u_2];
    char a[32], b[32], c[32];
    double x[4];
    long n;
    int i;
    (void)host_h;
    if (!isfinite(u1) || !isfinite(u2)) {
        model_format_real(a, sizeof a, t);
        model_format_real(b, sizeof b, isfinite(u1) ? u2 : u1);
        model_log(logger, MODEL_DISCARD, "t = %s: input %s = %s is not finite", a,
                  isfinite(u1) ? "u[2]" : "u[1]", b);
        return MODEL_DISCARD;
    }
    n = arm_n_substeps(h, d->substep, ARM_MAX_SUBSTEPS);
    if (n < 0) {
        model_format_real(a, sizeof a, h);
        model_format_real(b, sizeof b, d->substep);
        model_log(logger, MODEL_DISCARD, "step h = %s with substep = %s needs %.0f internal "
                  "steps; at most %ld are allowed (the step is refused before it starts)", a,
                  b, ceil(h / d->substep - 1e-9), ARM_MAX_SUBSTEPS);
        return MODEL_DISCARD;
    }
    memcpy(x, d->x, sizeof x);
    if (d->integrator == ARM_RK4) arm_rk4(t, h, n, x, u1, u2, &d->k);
    else arm_dp5(t, h, n, x, u1, u2, &d->k);
    for (i = 0; i < 4; i++)
        if (!isfinite(x[i])) {
            char u[2][32], from[4][32];
            int j;
            model_format_real(a, sizeof a, t);
            model_format_real(b, sizeof b, t + h);
            model_format_real(c, sizeof c, x[i]);
            model_format_real(u[0], sizeof u[0], u1);
            model_format_real(u[1], sizeof u[1], u2);
            for (j = 0; j < 4; j++) model_format_real(from[j], sizeof from[j], d->x[j]);
            model_log(logger, MODEL_DISCARD, "t = %s: the arm state diverged (non-finite) in "
                      "[%s, %s] with u = [%s, %s] from x = [%s, %s, %s, %s]: reached %s = %s",
                      a, a, b, u[0], u[1], from[0], from[1], from[2], from[3], X_NAMES[i], c);
            return MODEL_DISCARD;
        }
    memcpy(d->x, x, sizeof x);
    d->t = t + h;
    for (i = 0; i < 4; i++) values->real[X_INDEX[i]] = x[i];
    return MODEL_OK;
}

/* model.h: the arm's part of a state. The constants must be bit for bit those
 * model_initialize builds from the state's parameters (which pass its checks), the
 * integrator and substep those parameters, the arm state finite and published as the outputs,
 * the time finite. */
ModelStatus model_validate_state(const void *data, const ModelValues *values, int initialized,
                                 const ModelLogger *logger)
{
    const ArmData *d = (const ArmData *)data;
    ArmData fresh;
    char text[32];
    int i;
    if (!initialized) return model_state_block_zero(data, sizeof(ArmData), "an arm", logger);
    if (!isfinite(d->t)) {
        model_format_real(text, sizeof text, d->t);
        model_log(logger, MODEL_ERROR, "state refused: the arm's time %s is not finite", text);
        return MODEL_ERROR;
    }
    if (model_state_rebuild(&fresh, sizeof fresh, values, d->t, logger) != MODEL_OK)
        return MODEL_ERROR;
    if (memcmp(&d->k, &fresh.k, sizeof d->k) != 0 || d->integrator != fresh.integrator
        || d->pad_ != 0 || !(d->substep == fresh.substep)) {
        model_format_real(text, sizeof text, d->substep);
        model_log(logger, MODEL_ERROR, "state refused: the arm's constants, integrator or "
                  "substep (%s) are not those its parameters build", text);
        return MODEL_ERROR;
    }
    for (i = 0; i < 4; i++) {
        if (!isfinite(d->x[i])) {
            model_format_real(text, sizeof text, d->x[i]);
            model_log(logger, MODEL_ERROR, "state refused: the arm state %s = %s is not finite",
                      X_NAMES[i], text);
            return MODEL_ERROR;
        }
        if (!(values->real[X_INDEX[i]] == d->x[i])) {
            model_format_real(text, sizeof text, values->real[X_INDEX[i]]);
            model_log(logger, MODEL_ERROR, "state refused: the output %s = %s is not the arm "
                      "state", X_NAMES[i], text);
            return MODEL_ERROR;
        }
    }
    return MODEL_OK;
}
