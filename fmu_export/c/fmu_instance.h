/* fmu_instance.h - the instance core shared by the FMI 2.0 and FMI 3.0 glue.
 *
 * Everything that is the same in both FMI versions lives here, once: the life-cycle state
 * machine, value-reference lookup with type, causality and range checks, the latched failure,
 * the snapping of the host's times to its step grid, FMU states (get/set/free/serialize/
 * deserialize) and logging. fmi2_glue.c and fmi3_glue.c are thin translations of the
 * standard's function signatures onto these calls; a model file (model.h) knows neither.
 *
 * No global mutable state: every byte an instance uses is allocated through the allocator
 * its glue stored in it (FMI 2.0: the host's allocateMemory/freeMemory; FMI 3.0: calloc/free).
 */
#ifndef FMU_EXPORT_FMU_INSTANCE_H
#define FMU_EXPORT_FMU_INSTANCE_H

#include <stddef.h>

#include "model.h"

/* Life-cycle states (the FMI 2.0 names; FMI 3.0's Step Mode is STEP_COMPLETE). */
typedef enum {
    FMU_INSTANTIATED = 0,
    FMU_INITIALIZATION = 1,
    FMU_STEP_COMPLETE = 2,
    FMU_TERMINATED = 3,
    FMU_ERROR = 4
} FmuPhase;

#define FMU_FAILURE_CAPACITY 512

/* Glue state that is part of an FMU state (plain data, copied with memcpy). */
typedef struct {
    int phase;            /* FmuPhase */
    int failed;           /* a step failed (fmi2Discard); later steps are refused, latched */
    int outputs_stale;    /* a parameter changed before initialization: refresh the outputs */
    int pad_;
    double start_time;
    double time;          /* end of the last successful step (lastSuccessfulTime) */
    double grid_step;     /* the host's first communication step size (0: none yet) */
    char failure[FMU_FAILURE_CAPACITY]; /* the first failure message (NUL-terminated) */
} FmuGlueState;

typedef void *(*FmuAllocate)(void *env, size_t nobj, size_t size); /* zero-filled, like calloc */
typedef void (*FmuRelease)(void *env, void *obj);
/* Sends one finished message to the host's logger (the glue's translation). */
typedef void (*FmuHostLog)(void *host_env, const char *instance_name, ModelStatus status,
                           const char *category, const char *message);

typedef struct FmuStateBlock FmuStateBlock;

typedef struct {
    unsigned long magic;  /* FMU_INSTANCE_MAGIC while alive */
    int fmi_version;      /* 2 or 3 */
    char *name;           /* instance name (own copy) */
    FmuAllocate allocate;
    FmuRelease release;
    void *alloc_env;
    FmuHostLog host_log;
    void *host_env;
    int logging_on;
    unsigned int categories; /* bit mask of the enabled log categories */
    FmuGlueState g;
    ModelValues values;
    void *data;           /* the model's block of model_data_size() bytes */
    size_t data_size;
    FmuStateBlock *states; /* FMU states this instance allocated (a list: no foreign pointer
                            * is ever dereferenced) */
    int capture;          /* record the first failure message of the running call */
} FmuInstance;

/* Log categories, as the pythonfmu FMUs declare them (the modelDescription lists these). */
#define FMU_N_CATEGORIES 5
extern const char *const FMU_CATEGORY_NAMES[FMU_N_CATEGORIES];

/* Instantiation: NULL on failure (reported through host_log when it is given). */
FmuInstance *fmu_instantiate(const char *name, const char *token, int fmi_version,
                             FmuAllocate allocate, FmuRelease release, void *alloc_env,
                             FmuHostLog host_log, void *host_env, int logging_on);
void fmu_free(FmuInstance *inst);

/* 1 when `inst` is a live instance; otherwise 0 (nothing dereferenced beyond the magic). */
int fmu_valid(const FmuInstance *inst);

/* printf-style message from the glue: to the host logger (when enabled) and, for
 * discard/error/fatal, to stderr too. */
void fmu_log(FmuInstance *inst, ModelStatus status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

ModelStatus fmu_set_debug_logging(FmuInstance *inst, int on, size_t n,
                                  const char *const categories[]);

/* Life cycle. `fn` names the FMI function for messages. */
ModelStatus fmu_require_phase(FmuInstance *inst, const char *fn, unsigned int allowed_mask);
#define FMU_MASK(p) (1u << (p))
ModelStatus fmu_setup_experiment(FmuInstance *inst, const char *fn, double start_time);
ModelStatus fmu_enter_initialization(FmuInstance *inst, const char *fn);
ModelStatus fmu_exit_initialization(FmuInstance *inst, const char *fn);
ModelStatus fmu_do_step(FmuInstance *inst, const char *fn, double t, double h);
ModelStatus fmu_terminate(FmuInstance *inst, const char *fn);
ModelStatus fmu_reset(FmuInstance *inst, const char *fn);

/* Values. The checks come first and cover every element: on any error nothing is changed.
 * Index of a checked variable: fmu_variable(vr)->index. */
const ModelVariable *fmu_variable(unsigned int vr);
ModelStatus fmu_check_get(FmuInstance *inst, const char *fn, ModelType type,
                          const unsigned int vr[], size_t nvr);
ModelStatus fmu_check_set(FmuInstance *inst, const char *fn, ModelType type,
                          const unsigned int vr[], size_t nvr);
/* After fmu_check_set: 1 when the value of `var` is to be stored now (0: a fixed parameter
 * after initialization, ignored with the warning fmu_check_set logged). */
int fmu_settable_now(const FmuInstance *inst, const ModelVariable *var);
void fmu_stored(FmuInstance *inst, const ModelVariable *var); /* call after storing one */
ModelStatus fmu_set_string(FmuInstance *inst, const char *fn, const ModelVariable *var,
                           const char *value);
/* Before a get: refresh the outputs when parameters changed before initialization. */
void fmu_refresh_outputs(FmuInstance *inst);

/* FMU states (opaque blocks owned by the instance). */
ModelStatus fmu_get_state(FmuInstance *inst, const char *fn, void **state);
ModelStatus fmu_set_state(FmuInstance *inst, const char *fn, void *state);
ModelStatus fmu_free_state(FmuInstance *inst, const char *fn, void **state);
size_t fmu_serialized_size(void);
ModelStatus fmu_serialize(FmuInstance *inst, const char *fn, void *state, unsigned char *out,
                          size_t size);
ModelStatus fmu_deserialize(FmuInstance *inst, const char *fn, const unsigned char *in,
                            size_t size, void **state);

/* The step interval [t, t + h] on the host's grid (exposed for the tests of the glue). */
void fmu_snap_interval(FmuInstance *inst, double t, double h, double *ts, double *hs);

/* The grid snap: a time within MODEL_GRID_TOLERANCE * h0 of t0 + k h0 is taken as that grid
 * point (h0: the host's first step size), and a step between two grid points as a whole
 * number of h0 (FmiAdapter.grid_interval); the tolerance MODEL_GRID_TOLERANCE and why it is
 * 1e-3: model.h. */

#endif /* FMU_EXPORT_FMU_INSTANCE_H */
