/* type_reduction.h - Karnik-Mendel type reduction of crisp-consequent IT2 systems (eqs 3-4),
 * as the fuzzy bank does it (type_reduction.py, bank.py FuzzyBank._km), and numpy's summation.
 */
#ifndef FMU_CONTROLLER_TYPE_REDUCTION_H
#define FMU_CONTROLLER_TYPE_REDUCTION_H

#include "controller_config.h"

/* type_reduction._TIE_ULPS: a rule whose theta is within this many ulps (of max |theta|) of an
 * end value counts as left of the switch point. */
#define TR_TIE_ULPS 64.0

/* CTL_TYPE_REDUCTION of controller_config.h */
#define CTL_TR_KM 1
#define CTL_TR_NT 2
#define CTL_TR_BMM 3
#define CTL_TR_EKM 4
#define CTL_TR_EIASC 5
#define CTL_TR_EXHAUSTIVE 6

/* numpy.add.reduce of a[0..n-1]: pairwise summation (8 accumulators in blocks of <= 128,
 * sequential below 8 terms), as numpy's DOUBLE_pairwise_sum. */
double tr_pairwise_sum(const double *a, int n);

/* numpy.add.reduceat over one segment a[0..n-1] (n >= 1): a[0] + pairwise(a[1..n-1]). */
double tr_reduceat_sum(const double *a, int n);

/* FuzzyBank._km for one row of m rules (eqs 3, 4, 6): both ends by Karnik-Mendel iterations
 * with the tie tolerance, warm-started from `mask` (2 m flags: plane 0 the left end - upper
 * firing where theta <= y -, plane 1 the right end - lower firing where theta <= y) when `warm`
 * is nonzero, else from the mid-firing estimate. At most max_iter passes. On return `mask`
 * holds the converged switch flags, *y = (y_l + y_r) / 2 and xi = (xi_l + xi_r) / 2.
 * `work` holds 4 m doubles. Returns 0, or -1 when a zero denominator turned up (the bank's
 * general path; unreachable with the build-time firing bound of native_config.py). */
int tr_km_row(const double *w_lower, const double *w_upper, const double *theta, int m,
              unsigned char *mask, int warm, int max_iter, double *y, double *xi,
              double *work);

/* type_reduction._reduce, method "nt" (Nie-Tan closed form) on the bank's padded layout:
 * xi = (w_lower + w_upper) / sum(w_lower + w_upper), the sum over m_pad entries (the row's m
 * rules, then zeros). `work` holds m_pad doubles. */
void tr_nt_row(const double *w_lower, const double *w_upper, int m, int m_pad, double *xi,
               double *work);

/* type_reduction._reduce, method "bmm" (Biglarbegian-Melek-Mendel, m = n = 1/2), padded:
 * xi = 0.5 w_lower / sum w_lower + 0.5 w_upper / sum w_upper (w_upper / sum w_upper alone
 * when every lower firing is zero). `work` holds m_pad doubles. */
void tr_bmm_row(const double *w_lower, const double *w_upper, int m, int m_pad, double *xi,
                double *work);

/* Scratch of tr_exact_row for rows padded to m_pad rules. */
typedef struct {
    double t[CTL_MAX_RULES], lo[CTL_MAX_RULES], up[CTL_MAX_RULES]; /* sorted, padded */
    double th[CTL_MAX_RULES], wl[CTL_MAX_RULES], wu[CTL_MAX_RULES]; /* padded */
    double a[CTL_MAX_RULES + 1], b[CTL_MAX_RULES + 1];
    int order[CTL_MAX_RULES], tmp[CTL_MAX_RULES];
} TrExactWork;

/* type_reduction._reduce with an exact method other than the bank's KM (CTL_TYPE_REDUCTION =
 * CTL_TR_EKM, CTL_TR_EIASC or CTL_TR_EXHAUSTIVE) on one row of the bank's padded layout (m
 * rules, then zero firings and theta up to m_pad): the method's own end values (rows whose
 * iteration meets a zero denominator by enumeration), then basis_at_ends with the tie rule;
 * xi = (xi_l + xi_r) / 2 for the m rules. Returns 0, or -1 for a basis without weight (the
 * revival of basis_at_ends, unreachable with positive lower firing sums). */
int tr_exact_row(const double *w_lower, const double *w_upper, const double *theta, int m,
                 int m_pad, double *xi, TrExactWork *work);

#endif /* FMU_CONTROLLER_TYPE_REDUCTION_H */
