/* shim.c - test-only access to the native controller (fmu_controller/c/controller.c) through
 * ctypes: build from flat parameter arrays, step, read and write the whole state. */
#include <stddef.h>
#include <string.h>

#include "controller.h"

#if defined(_WIN32)
#define SHIM_EXPORT __declspec(dllexport)
#else
#define SHIM_EXPORT
#endif

/* sizes: [n, p, k, L, rows, n_params (the doubles of ControllerParams), sizeof(Controller)] */
SHIM_EXPORT void shim_layout(long out[7])
{
    out[0] = CTL_N;
    out[1] = CTL_P;
    out[2] = CTL_K;
    out[3] = CTL_L;
    out[4] = CTL_N_ROWS;
    out[5] = (long)(offsetof(ControllerParams, velocity) / sizeof(double));
    out[6] = (long)sizeof(Controller);
}

/* params: the doubles of ControllerParams in field order; velocity: CTL_VELOCITY_* */
SHIM_EXPORT void shim_init(Controller *c, const double *params, int velocity)
{
    ControllerParams p;
    memset(&p, 0, sizeof p);
    memcpy(&p, params, offsetof(ControllerParams, velocity));
    p.velocity = velocity;
    controller_init(c, &p);
}

SHIM_EXPORT void shim_reset(Controller *c)
{
    controller_reset(c);
}

/* returns the ControllerStatus; fail[0] = index, fail[1] = value */
SHIM_EXPORT int shim_step(Controller *c, double t, const double *x, const double *ref,
                          double *fail)
{
    ControllerFailure f = {0, 0.0};
    const ControllerStatus st = controller_step(c, t, x, ref, &f);
    fail[0] = (double)f.index;
    fail[1] = f.value;
    return (int)st;
}

/* u (k), s (p), e (p), y (rows), gain_a (p), gain_b (p), z (p), sign_s (p),
 * scalars [t, has_t, sigma_min, clipped_count, steps] */
SHIM_EXPORT void shim_outputs(const Controller *c, double *u, double *s, double *e, double *y,
                              double *ga, double *gb, double *z, double *sign_s, double *sc)
{
    memcpy(u, c->u, sizeof c->u);
    memcpy(s, c->s, sizeof c->s);
    memcpy(e, c->e, sizeof c->e);
    memcpy(y, c->y, sizeof c->y);
    memcpy(ga, c->gain_a, sizeof c->gain_a);
    memcpy(gb, c->gain_b, sizeof c->gain_b);
    memcpy(z, c->z, sizeof c->z);
    memcpy(sign_s, c->sign_s, sizeof c->sign_s);
    sc[0] = c->t;
    sc[1] = (double)c->has_t;
    sc[2] = c->sigma_min;
    sc[3] = (double)c->clipped_count;
    sc[4] = c->steps;
}

SHIM_EXPORT void shim_params_out(const Controller *c, double *theta, double *rate, double *xi,
                                 double *theta0)
{
    memcpy(theta, c->theta, sizeof c->theta);
    memcpy(rate, c->rate, sizeof c->rate);
    memcpy(xi, c->xi, sizeof c->xi);
    memcpy(theta0, c->bank.theta0, sizeof c->bank.theta0);
}

/* the numpy controller's state; vel: vel0, vel1, x_prev (3 p values), err_f (n p values);
 * mask (2 L flags, per row left then right) or NULL (cold) */
SHIM_EXPORT void shim_set_state(Controller *c, const double *theta, const double *rate,
                                const double *z, const double *sign_s, const double *vel,
                                double t, int has_t, const unsigned char *mask)
{
    memcpy(c->vel0, vel, sizeof c->vel0);
    memcpy(c->vel1, vel + CTL_P, sizeof c->vel1);
    memcpy(c->x_prev, vel + 2 * CTL_P, sizeof c->x_prev);
    memcpy(c->err_f, vel + 3 * CTL_P, sizeof c->err_f);
    memcpy(c->theta, theta, sizeof c->theta);
    memcpy(c->rate, rate, sizeof c->rate);
    memcpy(c->z, z, sizeof c->z);
    memcpy(c->sign_s, sign_s, sizeof c->sign_s);
    c->t = t;
    c->has_t = has_t;
    if (mask != NULL) {
        memcpy(c->bank.mask, mask, sizeof c->bank.mask);
        c->bank.has_mask = 1;
    } else {
        c->bank.has_mask = 0;
    }
}

/* the filters' state: vel0, vel1, x_prev (3 p values), then err_f (n p values) */
SHIM_EXPORT void shim_vel_out(const Controller *c, double *vel)
{
    memcpy(vel, c->vel0, sizeof c->vel0);
    memcpy(vel + CTL_P, c->vel1, sizeof c->vel1);
    memcpy(vel + 2 * CTL_P, c->x_prev, sizeof c->x_prev);
    memcpy(vel + 3 * CTL_P, c->err_f, sizeof c->err_f);
}

/* pinv_apply alone (G row-major p x k, v p values): u (k), sigma_min */
SHIM_EXPORT void shim_pinv(const double *g, const double *v, double *u, double *smin)
{
    pinv_apply(g, v, u, smin);
}

/* a timing loop: `n` steps h apart after the last one, on the rows of x, ref (n_inputs rows,
 * cycled); returns the number of failed steps */
SHIM_EXPORT int shim_time_steps(Controller *c, int n, int n_inputs, const double *x,
                                const double *ref, double h)
{
    ControllerFailure f;
    const double t0 = c->has_t ? c->t : -h;
    int i, bad = 0;
    for (i = 0; i < n; ++i) {
        const int r = i % n_inputs;
        bad += controller_step(c, t0 + (double)(i + 1) * h, x + r * CTL_NP,
                               ref + r * CTL_N_REF, &f) != CTL_OK;
    }
    return bad;
}

/* replay n recorded steps (t[i], x rows, ref rows) open loop; u_out (n k values) and
 * status_out (n values); returns the number of failed steps */
SHIM_EXPORT int shim_replay(Controller *c, int n, const double *t, const double *x,
                            const double *ref, double *u_out, int *status_out)
{
    ControllerFailure f;
    int i, j, bad = 0;
    for (i = 0; i < n; ++i) {
        const ControllerStatus st = controller_step(c, t[i], x + i * CTL_NP,
                                                    ref + i * CTL_N_REF, &f);
        status_out[i] = (int)st;
        bad += st != CTL_OK;
        for (j = 0; j < CTL_K; ++j)
            u_out[i * CTL_K + j] = c->u[j];
    }
    return bad;
}
