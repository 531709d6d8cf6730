/* fuzzy_bank.c - see fuzzy_bank.h; mirrors fmu_controller/bank.py (FuzzyBank) and the firing
 * of fmu_controller/rulebase.py (GridRuleBase.firing). */
#include "fuzzy_bank.h"

#include "type_reduction.h"

static const int SYS_NIN[CTL_N_SYS] = CTL_SYS_NIN;
static const int SYS_ENTRY0[CTL_N_SYS] = CTL_SYS_ENTRY0;
static const int SYS_FIRE0[CTL_N_SYS] = CTL_SYS_FIRE0;
static const int ENTRY_SLOT[CTL_N_ENTRIES] = CTL_ENTRY_SLOT;
const int BANK_SYS_ROWS[CTL_N_SYS] = CTL_SYS_ROWS;
const int BANK_SYS_RULES[CTL_N_SYS] = CTL_SYS_RULES;
const int BANK_SYS_ROW0[CTL_N_SYS] = CTL_SYS_ROW0;
const int BANK_SYS_THETA0[CTL_N_SYS] = CTL_SYS_THETA0;

/* FuzzyBank.__init__: partitions per entry (make_partition of Controller.__init__ and of
 * FuzzySuperTwisting.__init__), theta0 = repeat(row theta0, n_rules). */
void bank_init(FuzzyBank *bank, const double state_radius[CTL_NP],
               const double row_theta0[CTL_N_ROWS])
{
    int e, s, r, j;
    for (e = 0; e < CTL_N_BANK_INPUTS; ++e) {
        make_partition(&bank->part[e], e < CTL_NP ? state_radius[e] : 1.0);
        bank->uses[e] = 0;
    }
    for (e = 0; e < CTL_N_ENTRIES; ++e)
        bank->uses[ENTRY_SLOT[e]] += 1;
    for (s = 0; s < CTL_N_SYS; ++s)
        for (r = 0; r < BANK_SYS_ROWS[s]; ++r)
            for (j = 0; j < BANK_SYS_RULES[s]; ++j)
                bank->theta0[BANK_SYS_THETA0[s] + r * BANK_SYS_RULES[s] + j] =
                    row_theta0[BANK_SYS_ROW0[s] + r];
    bank->has_mask = 0;
}

/* GridRuleBase.firing of one system (eq. 2, product t-norm): the grades of each input (`gl`,
 * `gu`: per bank input, of its clipped value), successive outer products, the first input
 * varying slowest. */
static void system_firing(int s, const double gl[][CTL_N_SETS], const double gu[][CTL_N_SETS],
                          double *w_lower, double *w_upper)
{
    int i, a, b, size = CTL_N_SETS;
    const int first = ENTRY_SLOT[SYS_ENTRY0[s]];
    for (b = 0; b < CTL_N_SETS; ++b) {
        w_lower[b] = gl[first][b];
        w_upper[b] = gu[first][b];
    }
    for (i = 1; i < SYS_NIN[s]; ++i) {
        const double *gli = gl[ENTRY_SLOT[SYS_ENTRY0[s] + i]];
        const double *gui = gu[ENTRY_SLOT[SYS_ENTRY0[s] + i]];
        for (a = size - 1; a >= 0; --a) { /* in place, from the back */
            const double wl = w_lower[a], wu = w_upper[a];
            for (b = CTL_N_SETS - 1; b >= 0; --b) {
                w_lower[a * CTL_N_SETS + b] = wl * gli[b];
                w_upper[a * CTL_N_SETS + b] = wu * gui[b];
            }
        }
        size *= CTL_N_SETS;
    }
}

/* FuzzyBank.evaluate: type-1 rows xi = w / sum w, y = sum(theta xi); interval rows by
 * FuzzyBank._km (y = (y_l + y_r) / 2, xi = (xi_l + xi_r) / 2, eqs 3, 4, 6). */
int bank_evaluate(FuzzyBank *bank, const double v[CTL_N_BANK_INPUTS],
                  const double theta[CTL_L], double y[CTL_N_ROWS], double xi[CTL_L],
                  int *n_clipped)
{
    double w_lower[CTL_N_FIRE], w_upper[CTL_N_FIRE];
    double work[4 * CTL_MAX_RULES];
    int s, r, j, clipped = 0, status = 0;
    double gl[CTL_N_BANK_INPUTS][CTL_N_SETS], gu[CTL_N_BANK_INPUTS][CTL_N_SETS];
    /* FuzzyBank.firing: clip every input to its universe (counted once per entry reading
     * it), the grades of its sets, then each system's grid */
    for (s = 0; s < CTL_N_BANK_INPUTS; ++s) {
        int was_clipped;
        if (bank->uses[s] == 0)
            continue;
        partition_grades(&bank->part[s], partition_clip(&bank->part[s], v[s], &was_clipped),
                         gl[s], gu[s]);
        clipped += was_clipped * bank->uses[s];
    }
    for (s = 0; s < CTL_N_SYS; ++s)
        system_firing(s, (const double(*)[CTL_N_SETS])gl, (const double(*)[CTL_N_SETS])gu,
                      w_lower + SYS_FIRE0[s], w_upper + SYS_FIRE0[s]);
    *n_clipped = clipped;
    for (s = 0; s < CTL_N_SYS; ++s) {
        const int m = BANK_SYS_RULES[s];
        const double *wl = w_lower + SYS_FIRE0[s];
        const double *wu = w_upper + SYS_FIRE0[s];
#if !CTL_IT2
        /* up / spread(row_sums(up)); the sum is the same for every row of the system */
        const double inv = 1.0 / tr_reduceat_sum(wu, m); /* w / sum w as w * (1 / sum w) */
        (void)wl;
#endif
        for (r = 0; r < BANK_SYS_ROWS[s]; ++r) {
            const int off = BANK_SYS_THETA0[s] + r * m;
            const int row = BANK_SYS_ROW0[s] + r;
#if CTL_IT2 && CTL_TYPE_REDUCTION == CTL_TR_KM
            if (tr_km_row(wl, wu, theta + off, m, bank->mask + 2 * off, bank->has_mask,
                          CTL_MAX_RULES + 1, &y[row], xi + off, work) != 0)
                status = -1;
#elif CTL_IT2
            /* FuzzyBank._reduce_padded (closed forms), y = row_sums(theta xi) */
#if CTL_TYPE_REDUCTION == CTL_TR_NT
            tr_nt_row(wl, wu, m, CTL_MAX_RULES, xi + off, work);
#elif CTL_TYPE_REDUCTION == CTL_TR_BMM
            tr_bmm_row(wl, wu, m, CTL_MAX_RULES, xi + off, work);
#else
            if (tr_exact_row(wl, wu, theta + off, m, CTL_MAX_RULES, xi + off, &bank->exact))
                status = -1;
#endif
            for (j = 0; j < m; ++j)
                work[j] = theta[off + j] * xi[off + j];
            y[row] = tr_reduceat_sum(work, m);
#else
            for (j = 0; j < m; ++j) {
                xi[off + j] = wu[j] * inv;
                work[j] = theta[off + j] * xi[off + j];
            }
            y[row] = tr_reduceat_sum(work, m);
#endif
        }
    }
    (void)j;
    (void)work;
#if CTL_IT2 && CTL_TYPE_REDUCTION == CTL_TR_KM
    bank->has_mask = status == 0;
#endif
    return status;
}
