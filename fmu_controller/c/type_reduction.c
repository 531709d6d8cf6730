/* type_reduction.c - see type_reduction.h; mirrors fmu_controller/type_reduction.py and
 * FuzzyBank._km of fmu_controller/bank.py. */
#include "type_reduction.h"

#include <float.h>
#include <math.h>

/* numpy's DOUBLE_pairwise_sum (numpy/_core/src/umath/loops_utils.h.src), the order numpy's
 * add.reduce uses: sequential below 8 terms, 8 interleaved accumulators up to 128 terms,
 * recursive halves (multiples of 8) above. */
double tr_pairwise_sum(const double *a, int n)
{
    if (n < 8) {
        double res = 0.0;
        int i;
        for (i = 0; i < n; ++i)
            res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8], res;
        int i, j;
        for (j = 0; j < 8; ++j)
            r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (j = 0; j < 8; ++j)
                r[j] += a[i + j];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i)
            res += a[i];
        return res;
    }
    {
        int n2 = n / 2;
        n2 -= n2 % 8;
        return tr_pairwise_sum(a, n2) + tr_pairwise_sum(a + n2, n - n2);
    }
}

/* numpy.add.reduceat on one segment: the first element, plus the pairwise sum of the rest. */
double tr_reduceat_sum(const double *a, int n)
{
    return a[0] + tr_pairwise_sum(a + 1, n - 1);
}

/* One end of FuzzyBank._km: iterate ww = where(mask, below, above), y = sum(theta ww) / sum(ww),
 * mask = theta <= y + tol until the mask settles. Returns y; ww and den of the last pass. */
static double km_end(const double *below, const double *above, const double *theta, int m,
                     double tol, unsigned char *mk, int max_iter, double *ww, double *tw,
                     double *den_out)
{
    double y = 0.0, den = 0.0;
    int it, j;
    for (it = 0; it < max_iter; ++it) {
        double thr;
        int changed = 0;
        for (j = 0; j < m; ++j) {
            ww[j] = mk[j] ? below[j] : above[j];
            tw[j] = theta[j] * ww[j];
        }
        den = tr_reduceat_sum(ww, m);
        y = tr_reduceat_sum(tw, m) / den;
        thr = y + tol;
        for (j = 0; j < m; ++j) {
            const unsigned char nm = (unsigned char)(theta[j] <= thr);
            changed |= (nm != mk[j]);
            mk[j] = nm;
        }
        if (!changed)
            break;
    }
    *den_out = den;
    return y;
}

/* FuzzyBank._km, one row (eqs 3, 4: y_l = theta . xi_l, y_r = theta . xi_r; eq. 6:
 * xi = (xi_l + xi_r) / 2). The passes of each end are independent of the other rows and
 * ends, so the per-row loop gives numpy's global loop's values exactly. */
int tr_km_row(const double *w_lower, const double *w_upper, const double *theta, int m,
              unsigned char *mask, int warm, int max_iter, double *y, double *xi,
              double *work)
{
    double amax = 0.0, tol, y_l, y_r, den_l, den_r, half;
    double *ww = work, *tw = work + m;
    int j;
    for (j = 0; j < m; ++j) {
        const double a = fabs(theta[j]);
        if (a > amax)
            amax = a;
    }
    tol = (TR_TIE_ULPS * DBL_EPSILON) * amax;
    if (!warm) {
        double y0, thr;
        for (j = 0; j < m; ++j) {
            ww[j] = w_lower[j] + w_upper[j];
            tw[j] = theta[j] * ww[j];
        }
        y0 = tr_reduceat_sum(tw, m) / tr_reduceat_sum(ww, m);
        thr = y0 + tol;
        for (j = 0; j < m; ++j)
            mask[j] = mask[m + j] = (unsigned char)(theta[j] <= thr);
    }
    /* plane 0, left end: upper firing below the switch, lower above. xi_l = ww / den is
     * taken as ww * (1 / den) (at most an ulp from numpy's quotient; one division per row
     * instead of one per rule), and 0.5 (a + b) as 0.5 a + 0.5 b (exact). */
    y_l = km_end(w_upper, w_lower, theta, m, tol, mask, max_iter, ww, tw, &den_l);
    half = 0.5 * (1.0 / den_l);
    for (j = 0; j < m; ++j)
        xi[j] = ww[j] * half;
    /* plane 1, right end: lower firing below the switch, upper above */
    y_r = km_end(w_lower, w_upper, theta, m, tol, mask + m, max_iter, ww, tw, &den_r);
    half = 0.5 * (1.0 / den_r);
    for (j = 0; j < m; ++j)
        xi[j] += ww[j] * half;
    *y = 0.5 * (y_l + y_r);
    return (den_l == 0.0 || den_r == 0.0) ? -1 : 0;
}

/* numpy's sum over the last axis of the bank's padded (R, M_max) layout: the row, then zeros
 * (FuzzyBank._reduce_padded). */
static double padded_sum(const double *a, int m, int m_pad, double *work)
{
    int j;
    for (j = 0; j < m_pad; ++j)
        work[j] = j < m ? a[j] : 0.0;
    return tr_pairwise_sum(work, m_pad);
}

/* type_reduction._reduce, "nt" */
void tr_nt_row(const double *w_lower, const double *w_upper, int m, int m_pad, double *xi,
               double *work)
{
    double den;
    int j;
    for (j = 0; j < m; ++j)
        xi[j] = w_lower[j] + w_upper[j];
    den = padded_sum(xi, m, m_pad, work);
    for (j = 0; j < m; ++j)
        xi[j] = xi[j] / den;
}

/* type_reduction._reduce, "bmm" */
void tr_bmm_row(const double *w_lower, const double *w_upper, int m, int m_pad, double *xi,
                double *work)
{
    const double su = padded_sum(w_upper, m, m_pad, work);
    const double sl = padded_sum(w_lower, m, m_pad, work);
    int j;
    for (j = 0; j < m; ++j)
        xi[j] = sl > 0.0 ? 0.5 * w_lower[j] / sl + 0.5 * w_upper[j] / su : w_upper[j] / su;
}
