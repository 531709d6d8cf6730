/*
 * xlib_state_cycles_host.c - instantiate / initialize / step / get FMU states / free cycles
 * against a pythonfmu FMU's export library (fmu_export/c/fmi2_python_slave*.c), the host
 * leaving the states for fmi2FreeInstance to free (FMI 2.0 allows it: freeing the instance
 * frees everything it allocated). Run by tests/test_fmu_export_library.py.
 *
 * Usage: xlib_state_cycles_host LIBRARY RESOURCE_URI GUID CYCLES STATES_PER_CYCLE
 *
 * Prints
 *   LIVE <n>        the most host blocks (allocateMemory - freeMemory) still live after any
 *                   fmi2FreeInstance: 0 when the library frees everything it took
 *   RSS <a> <b>     the resident set in kB after the first tenth of the cycles and at the end
 *   DONE <cycles>
 * Exit code: 0, or 1 when a call failed (the failing call is printed).
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* FMI 2.0's allocateMemory/freeMemory carry no environment: the host counts its live blocks in
 * one counter of this test program (the FMU has no such state). */
static long live_blocks;

static void *alloc_cb(size_t n, size_t size)
{
    void *p = calloc(n, size);
    if (p) live_blocks++;
    return p;
}

static void free_cb(void *p)
{
    if (p) live_blocks--;
    free(p);
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env, (void)category;
    if (status >= fmi2Warning) fprintf(stderr, "LOG [%s] %d: %s\n", name, (int)status, message);
}

static long rss_kb(void)
{
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f) return -1;
    if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = -1;
    fclose(f);
    return resident * 4; /* 4 kB pages (x86_64, aarch64 Linux defaults) */
}

#define LOAD(name)                                                                             \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                                        \
    if (!name) {                                                                               \
        fprintf(stderr, "missing %s\n", #name);                                                \
        return 1;                                                                              \
    }

#define CALL(expr)                                                                             \
    do {                                                                                       \
        if ((expr) != fmi2OK) {                                                                \
            printf("FAILED %s (cycle %d)\n", #expr, k);                                        \
            return 1;                                                                          \
        }                                                                                      \
    } while (0)

int main(int argc, char **argv)
{
    if (argc != 6) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCE_URI GUID CYCLES STATES\n", argv[0]);
        return 2;
    }
    const char *uri = argv[2], *guid = argv[3];
    int cycles = atoi(argv[4]), nstates = atoi(argv[5]);
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 1;
    }
    LOAD(fmi2Instantiate);
    LOAD(fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode);
    LOAD(fmi2DoStep);
    LOAD(fmi2GetFMUstate);
    LOAD(fmi2Terminate);
    LOAD(fmi2FreeInstance);
    fmi2CallbackFunctions cb = {logger, alloc_cb, free_cb, NULL, NULL};
    long worst = 0, warm = -1;
    int k = 0;
    for (k = 0; k < cycles; k++) {
        fmi2Component c = fmi2Instantiate("cycle", fmi2CoSimulation, guid, uri, &cb, fmi2False,
                                          fmi2False);
        if (!c) {
            printf("FAILED fmi2Instantiate (cycle %d)\n", k);
            return 1;
        }
        CALL(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CALL(fmi2EnterInitializationMode(c));
        CALL(fmi2ExitInitializationMode(c));
        CALL(fmi2DoStep(c, 0.0, 1e-3, fmi2True));
        for (int i = 0; i < nstates; i++) {
            fmi2FMUstate s = NULL;
            CALL(fmi2GetFMUstate(c, &s)); /* never freed by the host */
        }
        CALL(fmi2Terminate(c));
        fmi2FreeInstance(c);
        if (live_blocks > worst) worst = live_blocks;
        if (k == cycles / 10) warm = rss_kb();
    }
    printf("LIVE %ld\n", worst);
    printf("RSS %ld %ld\n", warm, rss_kb());
    printf("DONE %d\n", k);
    return 0;
}
