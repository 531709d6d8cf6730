/* model.h - what the shared FMI glue (fmi2_glue.c, fmi3_glue.c) needs from a model file.
 *
 * Shape of the Reference-FMUs: one FMI glue per FMI version shared by every model, and per
 * model a small model file (controller_model.c, arm_model.c, reference_model.c) that knows its
 * variables by the indices of the generated model_variables.h and nothing of FMI.
 *
 * Rules for a model file:
 *  - all of its state lives in one fixed-size block of model_data_size() bytes that the glue
 *    allocates through the instance (zero-filled) and copies with memcpy for FMU state
 *    get/set/serialize: so the block holds no pointers and no global mutable state exists;
 *  - it reads inputs/parameters and writes outputs only through ModelValues, by the index
 *    macros of model_variables.h (R_q_1, R_gamma_g, R_gamma_g_LEN, ...);
 *  - it never calls exit/abort, never writes outside its block or the value arrays, and
 *    reports every failure through model_log() with the variable's FMI name and the value,
 *    returning MODEL_DISCARD (bad input / failed computation: the glue latches it) or
 *    MODEL_ERROR (bad parameter at initialization).
 */
#ifndef FMU_EXPORT_MODEL_H
#define FMU_EXPORT_MODEL_H

#include <math.h>
#include <stddef.h>

#include "model_variables.h" /* generated per FMU by fmu_export/native_variables.py */

typedef enum {
    MODEL_OK = 0,
    MODEL_WARNING = 1,
    MODEL_DISCARD = 2,
    MODEL_ERROR = 3,
    MODEL_FATAL = 4
} ModelStatus;

typedef enum { MODEL_REAL = 0, MODEL_INTEGER = 1, MODEL_BOOLEAN = 2, MODEL_STRING = 3 } ModelType;

typedef enum {
    MODEL_PARAMETER = 0,
    MODEL_INPUT = 1,
    MODEL_OUTPUT = 2,
    MODEL_LOCAL = 3
} ModelCausality;

typedef enum {
    MODEL_CONSTANT = 0,
    MODEL_FIXED = 1,
    MODEL_TUNABLE = 2,
    MODEL_DISCRETE = 3,
    MODEL_CONTINUOUS = 4
} ModelVariability;

/* One row of the generated variable table (model_variables.c). */
typedef struct {
    unsigned int vr;      /* FMI value reference */
    ModelType type;
    int index;            /* index into the value array of its type */
    ModelCausality causality;
    ModelVariability variability;
    const char *name;     /* FMI name, e.g. "gamma_g[1,2]" */
} ModelVariable;

/* The generated tables (model_variables.c); MODEL_VARIABLES ends with a sentinel row. */
extern const ModelVariable MODEL_VARIABLES[MODEL_N_VARIABLES + 1];
extern const double MODEL_REAL_START[MODEL_N_REAL + 1];
extern const int MODEL_INTEGER_START[MODEL_N_INTEGER + 1];
extern const int MODEL_BOOLEAN_START[MODEL_N_BOOLEAN + 1];
extern const char *const MODEL_STRING_START[MODEL_N_STRING + 1];

#define MODEL_STRING_CAPACITY 64 /* longest String value + 1 (longer values are refused) */

/* The current value of every variable, by type; part of the FMU state. (+1: no empty array.) */
typedef struct {
    double real[MODEL_N_REAL + 1];
    int integer[MODEL_N_INTEGER + 1];
    int boolean[MODEL_N_BOOLEAN + 1];
    char string[MODEL_N_STRING + 1][MODEL_STRING_CAPACITY];
} ModelValues;

/* Logging: the glue routes messages to the host's logger (and to stderr for failures). */
typedef struct {
    void (*log)(void *env, ModelStatus status, const char *category, const char *message);
    void *env;
} ModelLogger;

/* printf-style logging, implemented once in model_common.c (shared by every model). */
void model_log(const ModelLogger *logger, ModelStatus status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* A warning the user sees even with logging off, as the pythonfmu slaves' FmiAdapter.warn:
 * status MODEL_WARNING (category logStatusWarning) to the host's logger and on stderr. It is
 * handed to ModelLogger.log with the category MODEL_CATEGORY_STDERR. */
#define MODEL_CATEGORY_STDERR "stderr"
void model_warn(const ModelLogger *logger, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* A double as Python's repr writes it (shortest text that reads back; nan, inf, -inf): the
 * one formatter of every native message, so that they read as the pythonfmu FMUs' ones. */
void model_format_real(char *buf, size_t size, double x);

/* For model_validate_state: MODEL_OK when the `size` bytes of `data` are all zero (a state taken
 * before initialization carries no model), else MODEL_ERROR with a message naming `what`. */
ModelStatus model_state_block_zero(const void *data, size_t size, const char *what,
                                   const ModelLogger *logger);

/* For model_validate_state: `fresh` (`size` bytes) zeroed and initialized by this model's
 * model_initialize from a copy of `values` at `start_time`; MODEL_ERROR with a message when
 * the state's parameters do not pass its checks. */
ModelStatus model_state_rebuild(void *fresh, size_t size, const ModelValues *values,
                                double start_time, const ModelLogger *logger);

/* Grid snapping, the one rule of the glue and the models (and of the pythonfmu FMUs,
 * FmiAdapter._grid_index / GRID_SLACK): a host time t stands for the grid point t0 + k h0,
 * k = round((t - t0) / h0) >= 0 (h0: the host's first step size), when it is within
 * MODEL_GRID_TOLERANCE h0 of it; further off, the host has left the grid and t is used as
 * given. 1e-3, the pythonfmu FMUs' value, rather than the 1e-6 the native glue had: a host
 * that accumulates its clock in floats (t += h, as ecos does) drifts by about n^2 eps h
 * after n steps, 1.1e-6 h after 1e5 steps (100 s at 1 ms), beyond 1e-6 h, and under 1e-3 h
 * for two million steps; the same tolerance in both kinds keeps their times identical
 * under every host, and a real change of the step to a non-multiple is far above 1e-3 h. */
#define MODEL_GRID_TOLERANCE 1e-3

/* FmiAdapter.grid_time: t as the grid point t0 + k h0 it stands for, or t itself off the
 * grid (the rule above; shared by the model files that snap their own times). */
static inline double model_grid_time(double t, double t0, double h0)
{
    double k = floor((t - t0) / h0 + 0.5);
    if (k >= 0.0 && fabs(t - (t0 + k * h0)) <= MODEL_GRID_TOLERANCE * h0)
        return t0 + k * h0;
    return t;
}

/* ---- implemented by each model file ------------------------------------------------ */

/* Bytes of the model's state block. */
size_t model_data_size(void);

/* At exitInitializationMode (and after fmi2Reset + initialization): check every parameter
 * (MODEL_ERROR naming the variable, its value and the allowed range), build the model in the
 * zero-filled block `data` and publish the outputs at the start time. */
ModelStatus model_initialize(void *data, ModelValues *values, double start_time,
                             const ModelLogger *logger);

/* One communication step [t, t + h] (t and h already snapped to the host's grid by the glue;
 * host_h: the step size exactly as the host gave it): read inputs from `values`, advance,
 * write outputs. MODEL_DISCARD on a non-finite input or a failed computation (the glue
 * latches the failure). */
ModelStatus model_do_step(void *data, ModelValues *values, double t, double h, double host_h,
                          const ModelLogger *logger);

/* A state is a state of this FMU or it is refused: check the model block `data` of an FMU
 * state being deserialized or set (the glue has checked its own part and that every Real
 * parameter and output is finite; the checksum is against corruption, this is against
 * forgery). `initialized` is 0 for a state taken before exitInitializationMode (the block is
 * then the zero-filled one of a fresh instance), 1 after it. Every value finite and in its
 * range, every structural field (the model built from its parameters) exactly what
 * model_initialize builds from them, the outputs those of the model's state. MODEL_OK, or
 * MODEL_ERROR with a message naming the field and its value. `data` is not changed. */
ModelStatus model_validate_state(const void *data, const ModelValues *values, int initialized,
                                 const ModelLogger *logger);

#endif /* FMU_EXPORT_MODEL_H */
