/* type_reduction.c - see type_reduction.h; mirrors fmu_controller/type_reduction.py and
 * FuzzyBank._km of fmu_controller/bank.py. */
#include "type_reduction.h"

#include <float.h>
#include <math.h>

/* numpy's DOUBLE_pairwise_sum (numpy/_core/src/umath/loops_utils.h.src), the order numpy's
 * add.reduce uses: sequential below 8 terms, 8 interleaved accumulators up to 128 terms,
 * recursive halves (multiples of 8) above. pairwise_block: the first two cases (n <= 128),
 * inlined into the KM passes (their rows are that short). */
static inline double pairwise_block(const double *a, int n)
{
    if (n < 8) {
        double res = 0.0;
        int i;
        for (i = 0; i < n; ++i)
            res += a[i];
        return res;
    }
    {
        /* the 8 accumulators r[0..7] as scalars (kept in registers) */
        double r0 = a[0], r1 = a[1], r2 = a[2], r3 = a[3];
        double r4 = a[4], r5 = a[5], r6 = a[6], r7 = a[7], res;
        int i;
        for (i = 8; i < n - (n % 8); i += 8) {
            r0 += a[i];
            r1 += a[i + 1];
            r2 += a[i + 2];
            r3 += a[i + 3];
            r4 += a[i + 4];
            r5 += a[i + 5];
            r6 += a[i + 6];
            r7 += a[i + 7];
        }
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7));
        for (; i < n; ++i)
            res += a[i];
        return res;
    }
}

double tr_pairwise_sum(const double *a, int n)
{
    if (n <= 128)
        return pairwise_block(a, n);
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

/* tr_reduceat_sum for the KM passes, the rows of up to 129 rules inline. */
static inline double km_sum(const double *a, int n)
{
    return a[0] + (n - 1 <= 128 ? pairwise_block(a + 1, n - 1) : tr_pairwise_sum(a + 1, n - 1));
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
        den = km_sum(ww, m);
        y = km_sum(tw, m) / den;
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

/* The largest |theta[j]| of a row (np.maximum.reduceat(np.abs(theta))). */
static double abs_max(const double *theta, int m)
{
    double amax = 0.0;
    int j;
    for (j = 0; j < m; ++j) {
        const double a = fabs(theta[j]);
        if (a > amax)
            amax = a;
    }
    return amax;
}

/* The first KM pass of both ends at once from the switch flags `mask` (plane 0 left, plane 1
 * right: km_end's first iteration for each): the selected firings ww (left in ww[0..m),
 * right in ww[m..2m)), their sums den[2] and the end values y[2]. Returns the row's max
 * |theta| (a warm start needs the tie tolerance only after this pass). bounds[4]: per plane
 * the largest theta of a set flag and the smallest of a clear one (-inf, +inf for none), so
 * that the switch test theta <= thr keeps every flag exactly when bounds say so
 * (km_flags_hold). */
static double km_first_pass(const double *w_lower, const double *w_upper,
                            const double *theta, int m, const unsigned char *mask, double *ww,
                            double *tw, double den[2], double y[2], double bounds[4])
{
    double a_max = 0.0, in_l = -HUGE_VAL, out_l = HUGE_VAL, in_r = -HUGE_VAL, out_r = HUGE_VAL;
    int j;
    for (j = 0; j < m; ++j) {
        const double t = theta[j], lo = w_lower[j], up = w_upper[j];
        const double a = fabs(t);
        double wl, wr;
        a_max = a > a_max ? a : a_max;
        if (mask[j]) {
            wl = up;
            in_l = t > in_l ? t : in_l;
        } else {
            wl = lo;
            out_l = t < out_l ? t : out_l;
        }
        if (mask[m + j]) {
            wr = lo;
            in_r = t > in_r ? t : in_r;
        } else {
            wr = up;
            out_r = t < out_r ? t : out_r;
        }
        ww[j] = wl;
        ww[m + j] = wr;
        tw[j] = t * wl;
        tw[m + j] = t * wr;
    }
    den[0] = km_sum(ww, m);
    den[1] = km_sum(ww + m, m);
    y[0] = km_sum(tw, m) / den[0];
    y[1] = km_sum(tw + m, m) / den[1];
    bounds[0] = in_l;
    bounds[1] = out_l;
    bounds[2] = in_r;
    bounds[3] = out_r;
    return a_max;
}

/* Whether the switch test theta[j] <= thr gives every flag of a plane its present value: every
 * set flag's theta at most thr, every clear one's above it (bounds from km_first_pass; exact,
 * comparisons do not round). A NaN thr (a NaN theta makes y NaN) answers no, as does
 * thr = +inf without a clear flag: the caller then makes the test rule by rule. */
static int km_flags_hold(const double bounds[2], double thr)
{
    return bounds[0] <= thr && bounds[1] > thr;
}

/* xi = (xi_l + xi_r) / 2 of one row from the converged firings ww_l, ww_r: xi_l = ww_l / den_l
 * taken as ww_l * (1 / den_l) (at most an ulp from numpy's quotient; one division per row
 * instead of one per rule), 0.5 (a + b) as 0.5 a + 0.5 b (exact), so xi = ww_l half_l +
 * ww_r half_r. Two rules at a time, which the compiler's -O2 vectoriser takes. */
static void km_basis(const double *restrict ww_l, const double *restrict ww_r, double half_l,
                     double half_r, int m, double *restrict xi)
{
    int j;
    for (j = 0; j + 2 <= m; j += 2) {
        xi[j] = ww_l[j] * half_l + ww_r[j] * half_r;
        xi[j + 1] = ww_l[j + 1] * half_l + ww_r[j + 1] * half_r;
    }
    if (j < m)
        xi[j] = ww_l[j] * half_l + ww_r[j] * half_r;
}

/* FuzzyBank._km, one row (eqs 3, 4: y_l = theta . xi_l, y_r = theta . xi_r; eq. 6:
 * xi = (xi_l + xi_r) / 2). The passes of each end are independent of the other rows and
 * ends, so the per-row loop gives numpy's global loop's values exactly. Both ends make their
 * first pass together (km_first_pass); when its bounds show that the switch test keeps every
 * flag (the warm start's usual case) the test is known, else it is made rule by rule; an
 * end whose flags changed goes on in km_end. xi is formed once, from the final passes. */
int tr_km_row(const double *w_lower, const double *w_upper, const double *theta, int m,
              unsigned char *mask, int warm, int max_iter, double *y, double *xi,
              double *work)
{
    double amax, tol, thr_l, thr_r, den[2], ye[2], bounds[4];
    double *ww = work, *tw = work + 2 * m;
    int j, changed_l = 0, changed_r = 0;
    if (!warm) {
        double y0, thr;
        amax = abs_max(theta, m);
        tol = (TR_TIE_ULPS * DBL_EPSILON) * amax;
        for (j = 0; j < m; ++j) {
            ww[j] = w_lower[j] + w_upper[j];
            tw[j] = theta[j] * ww[j];
        }
        y0 = km_sum(tw, m) / km_sum(ww, m);
        thr = y0 + tol;
        for (j = 0; j < m; ++j)
            mask[j] = mask[m + j] = (unsigned char)(theta[j] <= thr);
        (void)km_first_pass(w_lower, w_upper, theta, m, mask, ww, tw, den, ye, bounds);
    } else {
        amax = km_first_pass(w_lower, w_upper, theta, m, mask, ww, tw, den, ye, bounds);
        tol = (TR_TIE_ULPS * DBL_EPSILON) * amax;
    }
    /* the switch test of the first pass */
    thr_l = ye[0] + tol;
    thr_r = ye[1] + tol;
    if (!(km_flags_hold(bounds, thr_l) && km_flags_hold(bounds + 2, thr_r))) {
        for (j = 0; j < m; ++j) {
            const unsigned char nl = (unsigned char)(theta[j] <= thr_l);
            const unsigned char nr = (unsigned char)(theta[j] <= thr_r);
            changed_l |= nl != mask[j];
            changed_r |= nr != mask[m + j];
            mask[j] = nl;
            mask[m + j] = nr;
        }
    }
    /* the ends that moved go on from their new flags */
    if (changed_l && max_iter > 1)
        ye[0] = km_end(w_upper, w_lower, theta, m, tol, mask, max_iter - 1, ww, tw, &den[0]);
    if (changed_r && max_iter > 1)
        ye[1] = km_end(w_lower, w_upper, theta, m, tol, mask + m, max_iter - 1, ww + m, tw + m,
                       &den[1]);
    km_basis(ww, ww + m, 0.5 * (1.0 / den[0]), 0.5 * (1.0 / den[1]), m, xi);
    *y = 0.5 * (ye[0] + ye[1]);
    return (den[0] == 0.0 || den[1] == 0.0) ? -1 : 0;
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

/* --- the other exact methods (type_reduction._ends_ekm, _ends_eiasc, _ends_exhaustive) --- */
#if CTL_IT2 && CTL_TYPE_REDUCTION >= CTL_TR_EKM

/* numpy.argsort(kind="stable"): a merge sort of the indices by theta (ties keep index order,
 * so every stable sort gives this permutation). */
static void stable_order(const double *theta, int m, int *order, int *tmp)
{
    int width, i;
    for (i = 0; i < m; ++i)
        order[i] = i;
    for (width = 1; width < m; width *= 2) {
        for (i = 0; i < m; i += 2 * width) {
            const int mid = i + width < m ? i + width : m;
            const int end = i + 2 * width < m ? i + 2 * width : m;
            int l = i, r = mid, o = i;
            while (l < mid && r < end)
                tmp[o++] = theta[order[r]] < theta[order[l]] ? order[r++] : order[l++];
            while (l < mid)
                tmp[o++] = order[l++];
            while (r < end)
                tmp[o++] = order[r++];
        }
        for (i = 0; i < m; ++i)
            order[i] = tmp[i];
    }
}

#if CTL_TYPE_REDUCTION == CTL_TR_EIASC
static double dot(const double *a, const double *b, int m)
{
    double s = 0.0;
    int j;
    for (j = 0; j < m; ++j)
        s += a[j] * b[j];
    return s;
}

#endif

#if CTL_TYPE_REDUCTION == CTL_TR_EKM
/* _ends_ekm's end(k0, first, second): EKM (Wu & Mendel 2009) from switch point k0 with
 * incremental sums; NaN when a zero denominator turned up. */
static double ekm_end(const double *t, const double *first, const double *second, int m,
                      int k0)
{
    double a = 0.0, b = 0.0, y;
    int k = k0, n, j, empty;
    for (j = 0; j < m; ++j) {
        const double w = j < k ? first[j] : second[j];
        a += t[j] * w;
        b += w;
    }
    empty = b == 0.0;
    y = a / b;
    for (n = 1; n < m + 2; ++n) {
        int k_new = 0, lo_k, hi_k;
        double sgn;
        for (j = 0; j < m; ++j)
            k_new += t[j] <= y;
        if (k_new < 1)
            k_new = 1;
        if (k_new > (m - 1 > 1 ? m - 1 : 1))
            k_new = m - 1 > 1 ? m - 1 : 1;
        if (k_new == k)
            break;
        lo_k = k < k_new ? k : k_new;
        hi_k = k < k_new ? k_new : k;
        sgn = k_new > k ? 1.0 : -1.0;
        for (j = lo_k; j < hi_k; ++j) { /* the rules between the switch points swap */
            const double dw = sgn * (first[j] - second[j]);
            a = a + t[j] * dw;
            b = b + dw;
        }
        empty |= b == 0.0;
        y = a / b;
        k = k_new;
    }
    return empty ? NAN : y;
}

#endif

/* _ends_exhaustive: every switch point by prefix sums (cumsum), the smallest (left) and the
 * largest (right) finite ratio. */
static void exhaustive_ends(const double *t, const double *lo, const double *up, int m,
                            double *y_l, double *y_r, TrExactWork *w)
{
    double s_tu = 0.0, s_tl = 0.0, s_u = 0.0, s_l = 0.0, tot_tl, tot_l, tot_tu, tot_u;
    int j, found_l = 0, found_r = 0;
    /* totals first (cumsum's last entries) */
    for (j = 0; j < m; ++j) {
        s_tu += t[j] * up[j];
        s_tl += t[j] * lo[j];
        s_u += up[j];
        s_l += lo[j];
    }
    tot_tu = s_tu;
    tot_tl = s_tl;
    tot_u = s_u;
    tot_l = s_l;
    s_tu = s_tl = s_u = s_l = 0.0;
    *y_l = NAN;
    *y_r = NAN;
    for (j = 0; j <= m; ++j) {
        const double left = (s_tu + (tot_tl - s_tl)) / (s_u + (tot_l - s_l));
        const double right = (s_tl + (tot_tu - s_tu)) / (s_l + (tot_u - s_u));
        if (isfinite(left) && (!found_l || left < *y_l)) {
            *y_l = left;
            found_l = 1;
        }
        if (isfinite(right) && (!found_r || right > *y_r)) {
            *y_r = right;
            found_r = 1;
        }
        if (j < m) {
            s_tu += t[j] * up[j];
            s_tl += t[j] * lo[j];
            s_u += up[j];
            s_l += lo[j];
        }
    }
    (void)w;
}

#if CTL_TYPE_REDUCTION == CTL_TR_EIASC
/* _ends_eiasc: EIASC (Wu & Nie 2011) from all-lower firing, rules moved to the upper firing
 * from the left (left end) or from the right (right end) until the stop condition. */
static void eiasc_ends(const double *t, const double *lo, const double *up, int m,
                       double *y_l, double *y_r)
{
    const double a0 = dot(t, lo, m);
    double a = a0, b = 0.0, y;
    int j, L, R;
    for (j = 0; j < m; ++j)
        b += lo[j];
    {
        const double b0 = b;
        *y_l = NAN;
        for (L = 0; L < m; ++L) {
            const double d = up[L] - lo[L];
            a = a + t[L] * d;
            b = b + d;
            y = a / b;
            if (y <= (L + 1 < m ? t[L + 1] : INFINITY)) {
                *y_l = y;
                break;
            }
        }
        a = a0;
        b = b0;
    }
    *y_r = NAN;
    for (R = m - 1; R >= 0; --R) {
        const double d = up[R] - lo[R];
        a = a + t[R] * d;
        b = b + d;
        y = a / b;
        if (y >= (R >= 1 ? t[R - 1] : -INFINITY)) {
            *y_r = y;
            break;
        }
    }
}

#endif

/* type_reduction._reduce (exact methods) and basis_at_ends, on one padded row */
int tr_exact_row(const double *w_lower, const double *w_upper, const double *theta, int m,
                 int m_pad, double *xi, TrExactWork *w)
{
    double y_l, y_r, amax = 0.0, tol, s_l, s_r, inv_l, inv_r;
    int j;
    for (j = 0; j < m_pad; ++j) {
        w->th[j] = j < m ? theta[j] : 0.0;
        w->wl[j] = j < m ? w_lower[j] : 0.0;
        w->wu[j] = j < m ? w_upper[j] : 0.0;
    }
    stable_order(w->th, m_pad, w->order, w->tmp);
    for (j = 0; j < m_pad; ++j) {
        w->t[j] = w->th[w->order[j]];
        w->lo[j] = w->wl[w->order[j]];
        w->up[j] = w->wu[w->order[j]];
    }
#if CTL_TYPE_REDUCTION == CTL_TR_EKM
    if (m_pad == 1) {
        y_l = y_r = w->t[0];
    } else {
        const int kl = (int)nearbyint((double)m_pad / 2.4);
        const int kr = (int)nearbyint((double)m_pad / 1.7);
        y_l = ekm_end(w->t, w->up, w->lo, m_pad, kl > 1 ? kl : 1);
        y_r = ekm_end(w->t, w->lo, w->up, m_pad, kr > 1 ? kr : 1);
    }
#elif CTL_TYPE_REDUCTION == CTL_TR_EIASC
    eiasc_ends(w->t, w->lo, w->up, m_pad, &y_l, &y_r);
#else
    exhaustive_ends(w->t, w->lo, w->up, m_pad, &y_l, &y_r, w);
#endif
    if (!(isfinite(y_l) && isfinite(y_r))) /* a zero denominator: enumerate the row */
        exhaustive_ends(w->t, w->lo, w->up, m_pad, &y_l, &y_r, w);
    /* basis_at_ends: rules with theta <= y + tol count as left of the switch point */
    for (j = 0; j < m_pad; ++j) {
        const double a = fabs(w->th[j]);
        if (a > amax)
            amax = a;
    }
    tol = (TR_TIE_ULPS * DBL_EPSILON) * amax;
    for (j = 0; j < m_pad; ++j) {
        w->a[j] = w->th[j] <= y_l + tol ? w->wu[j] : w->wl[j];
        w->b[j] = w->th[j] <= y_r + tol ? w->wl[j] : w->wu[j];
    }
    s_l = tr_pairwise_sum(w->a, m_pad);
    s_r = tr_pairwise_sum(w->b, m_pad);
    if (s_l == 0.0 || s_r == 0.0)
        return -1;
    inv_l = 1.0 / s_l;
    inv_r = 1.0 / s_r;
    for (j = 0; j < m; ++j)
        xi[j] = 0.5 * (w->a[j] * inv_l + w->b[j] * inv_r);
    return 0;
}
#endif /* the other exact methods */
