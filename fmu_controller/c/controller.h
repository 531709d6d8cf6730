/* controller.h - the adaptive fuzzy sliding-mode controllers IT2-AFSTC (eq. 23), FSTC (eq. 35)
 * and FSMC (eq. 34) as plain C99 (controllers.py, class Controller).
 *
 * The structure (n, p, k, rule bases, sets, type reduction, reaching law, options) is fixed at
 * build time by controller_config.h (rendered by fmu_controller/native_config.py); the values
 * a user tunes arrive in ControllerParams. A Controller is one fixed-size block without
 * pointers: copy it with memcpy to save or restore its state. It knows nothing of FMI.
 */
#ifndef FMU_CONTROLLER_CONTROLLER_H
#define FMU_CONTROLLER_CONTROLLER_H

#include "controller_config.h"
#include "differentiator.h"
#include "fuzzy_bank.h"
#include "projection.h"
#include "reaching.h"

#define CTL_PINV_RCOND 1e-6 /* controllers.PINV_RCOND */
#define CTL_N_REF ((CTL_N + 1) * CTL_P)

/* ControllerConfig.velocity: where the controller's x' comes from (n = 2 only). */
#define CTL_VELOCITY_MEASURED 0
#define CTL_VELOCITY_LEVANT 1
#define CTL_VELOCITY_LOWPASS 2

/* The tunable values (ControllerConfig fields; matrices row-major p x k), the options beyond
 * the paper included. Unused gains of the other reaching laws are ignored. The doubles come
 * first (velocity last). */
typedef struct {
    double lam[CTL_P];
    double gamma_f[CTL_P];
    double gamma_g[CTL_P * CTL_K];
    double gamma_a[CTL_P], gamma_b[CTL_P];
    double alpha[CTL_P], beta[CTL_P];
    double mu[CTL_P];
    double g_hat0[CTL_P * CTL_K];
    double state_radius[CTL_NP];
    double s_radius[CTL_P];
    double state_centre[CTL_NP];   /* universe centres c (0: the paper's [-r, r]) */
    double s_centre[CTL_P];
    double phi[CTL_P];             /* boundary layer of z (0: sign(s); the sign law ignores it) */
    double g_floor;                /* G-hat projection margin (0: off) */
    double vel_tau;                /* time constant of the velocity low-pass (s, > 0) */
    double diff_lipschitz;         /* L of Levant's differentiator (> 0) */
    double err_tau;                /* time constant of the error low-pass (s, 0: off) */
    double leakage;                /* sigma-modification rate towards theta0 (0: off) */
    double gain_a0[CTL_P];         /* the gains a_i, b_i the fuzzy gain systems start from */
    double gain_b0[CTL_P];         /* (IT2-AFSTC; 0: theta = 0, as published) */
    int velocity;                  /* CTL_VELOCITY_* */
} ControllerParams;

typedef enum {
    CTL_OK = 0,
    CTL_HELD = 1,         /* on_invalid = "hold": a non-finite input, the last u returned */
    CTL_BAD_INPUT = 2,    /* a non-finite t (index -1), x[index] or ref[index - n p] */
    CTL_BAD_TIME = 3,     /* t before the last step (value = the last step's t) */
    CTL_BAD_CONTROL = 4,  /* the control is not finite (value = sigma_min of G-hat) */
    CTL_BAD_FIRING = 5,   /* type reduction met a zero denominator */
    CTL_BAD_STATE = 6     /* a learned quantity of the step would be non-finite (index: the
                           * quantity CTL_Q_* times CTL_Q_STRIDE plus the element; value: it) */
} ControllerStatus;

/* The quantities controller_step checks before it commits a step (CTL_BAD_STATE). */
enum {
    CTL_Q_THETA = 0, CTL_Q_RATE, CTL_Q_Y, CTL_Q_Z, CTL_Q_U, CTL_Q_S, CTL_Q_E, CTL_Q_GAIN_A,
    CTL_Q_GAIN_B, CTL_Q_SIGMA_MIN, CTL_Q_VEL0, CTL_Q_VEL1, CTL_Q_ERR_F, CTL_Q_COUNT
};
#define CTL_Q_STRIDE 1000000

/* What went wrong in a failed step (the state is then exactly as before the step). */
typedef struct {
    int index;
    double value;
} ControllerFailure;

typedef struct {
    /* fixed by controller_init */
    ControllerParams params;
    ReachingGains reaching;
    double s_weight[CTL_N][CTL_P]; /* sliding_surface_weights (eq. 7) */
    double inv_s_radius[CTL_P];
    double neg_gamma[CTL_N_ROWS];  /* -gamma per bank row: theta' = -gamma factor xi */
    double phi[CTL_P];             /* phi (zero for the sign law) */
    double g_diag_sign[CTL_P];     /* sign of G-hat(0)'s diagonal (the projection keeps it) */
    FuzzyBank bank;
    /* state (Controller.reset / get_state) */
    double theta[CTL_L], rate[CTL_L];
    double z[CTL_P], sign_s[CTL_P];
    /* velocity estimator (velocity != measured): z0, z1 (Levant) or the filtered x'
     * (low-pass, in vel1), and the last measured x */
    double vel0[CTL_P], vel1[CTL_P], x_prev[CTL_P];
    double err_f[CTL_NP];          /* the filtered errors e^(m) (err_tau > 0) */
    double u[CTL_K], s[CTL_P], e[CTL_P];
    double y[CTL_N_ROWS];          /* bank outputs: F-hat, G-hat (row-major), gain systems */
    double gain_a[CTL_P], gain_b[CTL_P];
    double t;
    int has_t;                     /* 0: no step yet (Controller.t is None) */
    int clipped_count;
    double steps;
    double sigma_min;
    /* scratch of one step (not state) */
    double xi[CTL_L], theta_next[CTL_L], rate_next[CTL_L], y_next[CTL_N_ROWS];
} Controller;

/* Controller.__init__ + reset: build the controller from validated parameters. */
void controller_init(Controller *c, const ControllerParams *params);

/* Controller.reset: back to the freshly built state. */
void controller_reset(Controller *c);

/* Controller.step_values (eqs 7, 8, 11/23, 13, 24): one sampled-data step at t with the
 * measured state x (n p values) and the reference ref ((n + 1) p values). CTL_OK: c->u, s,
 * e, y, gain_a, gain_b, sigma_min, clipped_count hold the step's results. Any other status
 * leaves the state as it was (only the KM warm start may change) and fills *failure. */
ControllerStatus controller_step(Controller *c, double t, const double x[CTL_NP],
                                 const double ref[CTL_N_REF], ControllerFailure *failure);

/* controllers.pinv_apply: u = G^+ v (Moore-Penrose, singular values below
 * CTL_PINV_RCOND * sigma_max dropped) and sigma_min of G (p x k, row-major). A G with a
 * non-finite singular value gives u = NaN and sigma_min = NaN (never a silently dropped one). */
void pinv_apply(const double g[CTL_P * CTL_K], const double v[CTL_P], double u[CTL_K],
                double *sigma_min);

/* The name of a CTL_Q_* quantity ("theta", "gain_b", ...) for messages. */
const char *controller_quantity_name(int quantity);

#endif /* FMU_CONTROLLER_CONTROLLER_H */
