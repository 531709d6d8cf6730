/*
 * Minimal FMI 2.0 co-simulation host in C (no Python of its own), used by
 * tests/test_fmu_c_host.py to show that the project's pythonfmu FMUs run in a
 * non-Python tool.
 *
 * Build:  gcc -O2 -std=c99 -I<fmpy>/c-code fmi2_host.c -ldl -o fmi2_host
 * Run:    PYTHONPATH=<site-packages with numpy> \
 *         ./fmi2_host <unzipped FMU dir> <modelIdentifier> <guid> <n_steps> <step_size> \
 *                     [vr=value ...] -- [output vr ...]
 *
 * Every "vr=value" pair is set with fmi2SetReal before each step (constant inputs);
 * after the last step the outputs are printed as "vr value" lines (%.17g). Exit code 0
 * if every call returned fmi2OK, 2 if a doStep returned fmi2Discard, 1 otherwise.
 * The host frees the instance and returns from main: exit-time destructors run as in any
 * ordinary tool.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    printf("LOG [%s] status=%d category=%s: ", name ? name : "?", (int)status,
           category ? category : "");
    vprintf(message, args);
    printf("\n");
    va_end(args);
}

#define LOAD(var, type, name)                                                  \
    type var = (type)dlsym(lib, name);                                         \
    if (!var) {                                                                \
        fprintf(stderr, "missing symbol %s\n", name);                          \
        return 1;                                                              \
    }

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s dir modelIdentifier guid n_steps step [vr=value ...] -- [vr ...]\n",
                argv[0]);
        return 1;
    }
    const char *dir = argv[1];
    const char *ident = argv[2];
    const char *guid = argv[3];
    long n_steps = atol(argv[4]);
    double h = atof(argv[5]);

    fmi2ValueReference in_vr[64];
    fmi2Real in_val[64];
    size_t n_in = 0;
    fmi2ValueReference out_vr[64];
    size_t n_out = 0;
    int after_sep = 0;
    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "--") == 0) {
            after_sep = 1;
            continue;
        }
        if (!after_sep && n_in < 64) {
            char *eq = strchr(argv[i], '=');
            if (!eq) {
                fprintf(stderr, "bad input spec %s\n", argv[i]);
                return 1;
            }
            *eq = '\0';
            in_vr[n_in] = (fmi2ValueReference)atol(argv[i]);
            in_val[n_in] = atof(eq + 1);
            n_in++;
        } else if (after_sep && n_out < 64) {
            out_vr[n_out++] = (fmi2ValueReference)atol(argv[i]);
        }
    }

    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, ident);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
    LOAD(instantiate, fmi2InstantiateTYPE *, "fmi2Instantiate");
    LOAD(setup, fmi2SetupExperimentTYPE *, "fmi2SetupExperiment");
    LOAD(enter_init, fmi2EnterInitializationModeTYPE *, "fmi2EnterInitializationMode");
    LOAD(exit_init, fmi2ExitInitializationModeTYPE *, "fmi2ExitInitializationMode");
    LOAD(set_real, fmi2SetRealTYPE *, "fmi2SetReal");
    LOAD(get_real, fmi2GetRealTYPE *, "fmi2GetReal");
    LOAD(do_step, fmi2DoStepTYPE *, "fmi2DoStep");
    LOAD(terminate, fmi2TerminateTYPE *, "fmi2Terminate");
    LOAD(free_instance, fmi2FreeInstanceTYPE *, "fmi2FreeInstance");

    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 1;
    }
    if (setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 1;
    if (enter_init(c) != fmi2OK) return 1;
    if (exit_init(c) != fmi2OK) return 1;
    int rc = 0;
    long k;
    for (k = 0; k < n_steps; k++) {
        if (n_in && set_real(c, in_vr, n_in, in_val) != fmi2OK) {
            rc = 1;
            break;
        }
        fmi2Status st = do_step(c, (double)k * h, h, fmi2True);
        if (st == fmi2Discard) {
            rc = 2;
            break;
        }
        if (st != fmi2OK) {
            rc = 1;
            break;
        }
    }
    printf("STEPS %ld\n", k);
    if (n_out) {
        fmi2Real out_val[64];
        if (get_real(c, out_vr, n_out, out_val) != fmi2OK) rc = 1;
        for (size_t i = 0; i < n_out; i++) printf("OUT %u %.17g\n", out_vr[i], out_val[i]);
    }
    terminate(c);
    free_instance(c);
    return rc;
}
