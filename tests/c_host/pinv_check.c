/* pinv_check.c - pinv_apply (fmu_controller/c/controller.c) on a G-hat with a non-finite
 * entry: the pseudo-inverse must not drop a NaN/inf singular value as if it were below the
 * cutoff (which gave a finite u from a broken G-hat). Compiled with a controller FMU's shipped
 * sources (controller_config.h fixes p and k); prints one line per case:
 *   CASE <name> u_finite=<0|1> sigma_finite=<0|1>
 */
#include <math.h>
#include <stdio.h>

#include "controller.h"

static void run(const char *name, const double g[CTL_P * CTL_K])
{
    double v[CTL_P], u[CTL_K], smin = 0.0;
    int i, finite = 1;
    for (i = 0; i < CTL_P; ++i) v[i] = 1.0;
    pinv_apply(g, v, u, &smin);
    for (i = 0; i < CTL_K; ++i) finite = finite && isfinite(u[i]);
    printf("CASE %s u_finite=%d sigma_finite=%d\n", name, finite, isfinite(smin) ? 1 : 0);
}

int main(void)
{
    double g[CTL_P * CTL_K];
    int i, j, e;
    const double bad[2] = {NAN, INFINITY};
    const char *const names[2] = {"nan", "inf"};
    for (e = 0; e < 2; ++e)
        for (j = 0; j < CTL_P * CTL_K; ++j) {
            char name[32];
            for (i = 0; i < CTL_P * CTL_K; ++i) g[i] = (i % (CTL_K + 1) == 0) ? 2.0 : 0.1;
            g[j] = bad[e];
            snprintf(name, sizeof name, "%s@%d", names[e], j);
            run(name, g);
        }
    for (i = 0; i < CTL_P * CTL_K; ++i) g[i] = (i % (CTL_K + 1) == 0) ? 2.0 : 0.1;
    run("healthy", g);
    return 0;
}
