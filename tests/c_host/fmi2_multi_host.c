/*
 * FMI 2.0 co-simulation host in C running several FMUs in one process (no Python of its own),
 * used by tests/test_exit_clean.py: each FMU is loaded, instantiated and initialised, all are
 * stepped together n_steps times (no connections: every input keeps its start value), then
 * terminated and freed, and main returns normally (exit-time destructors run as in any tool).
 *
 * Build:  gcc -O2 -std=c99 -I<fmpy>/c-code fmi2_multi_host.c -ldl -o fmi2_multi_host
 * Run:    ./fmi2_multi_host <n_steps> <step_size> <dir> <modelIdentifier> <guid> [<dir> <id> <guid> ...]
 *
 * Prints "STEPS <k>" and exits 0 when every call returned fmi2OK, 1 otherwise.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_FMUS 8

typedef struct {
    void *lib;
    fmi2Component c;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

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

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) fprintf(stderr, "missing symbol %s\n", name);
    return p;
}

/* Load, instantiate and initialise one FMU; 0 on success. */
static int open_fmu(Fmu *f, const char *dir, const char *ident, const char *guid,
                    const fmi2CallbackFunctions *cb)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, ident);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)sym(f->lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)sym(f->lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter =
        (fmi2EnterInitializationModeTYPE *)sym(f->lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave =
        (fmi2ExitInitializationModeTYPE *)sym(f->lib, "fmi2ExitInitializationMode");
    f->do_step = (fmi2DoStepTYPE *)sym(f->lib, "fmi2DoStep");
    f->terminate = (fmi2TerminateTYPE *)sym(f->lib, "fmi2Terminate");
    f->free_instance = (fmi2FreeInstanceTYPE *)sym(f->lib, "fmi2FreeInstance");
    if (!instantiate || !setup || !enter || !leave || !f->do_step || !f->terminate ||
        !f->free_instance)
        return 1;
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    f->c = instantiate(ident, fmi2CoSimulation, guid, uri, cb, fmi2False, fmi2False);
    if (!f->c) {
        fprintf(stderr, "fmi2Instantiate of %s returned NULL\n", ident);
        return 1;
    }
    if (setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 1;
    if (enter(f->c) != fmi2OK) return 1;
    return leave(f->c) != fmi2OK;
}

int main(int argc, char **argv)
{
    if (argc < 6 || (argc - 3) % 3 != 0 || (argc - 3) / 3 > MAX_FMUS) {
        fprintf(stderr, "usage: %s n_steps step dir modelIdentifier guid [dir id guid ...] "
                "(at most %d FMUs)\n", argv[0], MAX_FMUS);
        return 1;
    }
    long n_steps = atol(argv[1]);
    double h = atof(argv[2]);
    int n = (argc - 3) / 3;
    Fmu fmus[MAX_FMUS];
    memset(fmus, 0, sizeof fmus);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int rc = 0;
    for (int i = 0; i < n && !rc; i++)
        rc = open_fmu(&fmus[i], argv[3 + 3 * i], argv[4 + 3 * i], argv[5 + 3 * i], &cb);
    long k = 0;
    for (; !rc && k < n_steps; k++)
        for (int i = 0; i < n && !rc; i++)
            rc = fmus[i].do_step(fmus[i].c, (double)k * h, h, fmi2True) != fmi2OK;
    printf("STEPS %ld\n", k);
    for (int i = 0; i < n; i++) {
        if (!fmus[i].c) continue;
        if (fmus[i].terminate(fmus[i].c) != fmi2OK) rc = 1;
        fmus[i].free_instance(fmus[i].c);
    }
    return rc;
}
