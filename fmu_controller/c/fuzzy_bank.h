/* fuzzy_bank.h - the controller's adaptive fuzzy systems evaluated as one bank (bank.py).
 *
 * Systems, in order: F-hat (p rows over the state inputs CTL_F_INPUTS), G-hat (p k rows over
 * CTL_G_INPUTS), then for the fuzzy super-twisting law the 2 p single-input gain systems
 * a[1..p], b[1..p] over s_i / s_radius_i. The bank's input vector is [x (n p values),
 * s_i / s_radius_i (p values)]. Parameters are one flat vector of CTL_L entries: per system
 * its rows one after the other, each with all the system's rules (FuzzyBank's layout).
 * Rules cover the full grid of the inputs' sets, the first input varying slowest (rulebase.py).
 */
#ifndef FMU_CONTROLLER_FUZZY_BANK_H
#define FMU_CONTROLLER_FUZZY_BANK_H

#include "controller_config.h"
#include "membership.h"
#include "type_reduction.h"

typedef struct {
    Partition part[CTL_N_BANK_INPUTS]; /* the sets of each bank input (a partition depends
                                          * on the input alone, so entries share it) */
    int uses[CTL_N_BANK_INPUTS];       /* how many (system, input) entries read each input */
    double theta0[CTL_L];                  /* initial parameters (FuzzyBank.theta0) */
    unsigned char mask[2 * CTL_L];         /* KM warm start: per row, left then right flags */
    int has_mask;                          /* 0: cold start (FuzzyBank._mask is None) */
#if CTL_IT2 && CTL_TYPE_REDUCTION >= CTL_TR_EKM
    TrExactWork exact;                     /* scratch of the other exact methods */
#endif
} FuzzyBank;

/* FuzzyBank.__init__ with the partitions of Controller.__init__: state_radius (n p values)
 * gives the universes of the F and G inputs, the gain systems live on [-1, 1]; row_theta0
 * (CTL_N_ROWS values: 0 for F, G_hat0 row-major for G, 0 for the gains) the initial
 * consequent of every rule of each row. */
void bank_init(FuzzyBank *bank, const double state_radius[CTL_NP],
               const double row_theta0[CTL_N_ROWS]);

/* FuzzyBank.evaluate: outputs y (per row), bases xi (flat, CTL_L) and the number of clipped
 * (system, input) values, at the bank inputs v (CTL_N_BANK_INPUTS) with parameters theta.
 * Returns 0, or -1 when type reduction met a zero denominator. Updates the KM warm start. */
int bank_evaluate(FuzzyBank *bank, const double v[CTL_N_BANK_INPUTS],
                  const double theta[CTL_L], double y[CTL_N_ROWS], double xi[CTL_L],
                  int *n_clipped);

/* Layout of the bank (constants of controller_config.h as arrays). */
extern const int BANK_SYS_ROWS[CTL_N_SYS];   /* rows of each system */
extern const int BANK_SYS_RULES[CTL_N_SYS];  /* rules of each system */
extern const int BANK_SYS_ROW0[CTL_N_SYS];   /* first bank row of each system */
extern const int BANK_SYS_THETA0[CTL_N_SYS]; /* first parameter entry of each system */

#endif /* FMU_CONTROLLER_FUZZY_BANK_H */
