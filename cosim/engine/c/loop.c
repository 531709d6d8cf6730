/* loop.c - the master's per-period loop in C (cosim/engine/cloop.py compiles and drives it).
 *
 * The same FMI calls in the same order on the same buffers as the generated Python loop
 * (cosim/engine/loopgen.py), for a system whose every component is an FMI 2.0 or 3.0 binary:
 * a list of operations per period (set inputs, do a step, get outputs, check the outputs are
 * finite), then the record row and the stop conditions. It knows no model: function pointers,
 * instances, value references and buffers come from fmpy's loaded libraries through ctypes.
 *
 * Return codes are the Python loop's: -1 when periods k0..k1-1 all went well, else
 * (unit * 10 + what) * 10 + status (what: 0 Set Real, 1 DoStep, 2 Get Real, 3 a non-finite
 * output, 4/5 Set/Get Integer, 6/7 Set/Get Boolean, 8 terminateSimulation) with *k_out the
 * period that failed, or the stop condition's code (stop_code[j]) when condition j held after
 * period *k_out.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#if defined(_WIN32)
#define LOOP_EXPORT __declspec(dllexport)
#else
#define LOOP_EXPORT __attribute__((visibility("default")))
#endif

enum { OP_SET = 0, OP_STEP = 1, OP_GET = 2, OP_NAN = 3 };
enum { VAL_REAL = 0, VAL_INT = 1, VAL_BOOL = 2 }; /* a buffer's C type: double, int, bool */

typedef void (*AnyFn)(void); /* any function pointer (cast back to its type to call it) */
typedef int (*Fmi2Values)(void *c, const unsigned int *vr, size_t n, void *values);
typedef int (*Fmi3Values)(void *c, const unsigned int *vr, size_t n, void *values, size_t nv);
typedef int (*Fmi2DoStep)(void *c, double t, double h, int no_set_state_prior);
typedef int (*Fmi3DoStep)(void *c, double t, double h, bool no_set_state_prior, bool *event,
                          bool *terminate, bool *early_return, double *last_time);

/* One operation (cloop.Op mirrors this layout). */
typedef struct {
    int kind;            /* OP_* */
    int unit;            /* index in the step order (the progress word holds unit + 1) */
    int fmi;             /* 2 or 3 */
    int code;            /* (unit * 10 + what) * 10: the failure code without the status */
    int64_t mult;        /* the operation runs in the periods k with k % mult == 0 */
    int64_t n;           /* values */
    AnyFn fn;            /* the FMI function */
    void *inst;          /* the instance */
    const unsigned int *vr;
    void *buf;           /* the values handed to the call (a bus slice or a buffer of its own) */
    int buf_type;        /* VAL_*: the C type of buf */
    /* OP_SET with a gather: buf[j] = src[idx[j]] (* fac[j] + off[j] when fac is not NULL) */
    const int64_t *idx;  /* NULL: buf is the bus slice itself */
    const void *src;     /* the bus the gather reads (double or int) */
    const double *fac, *off;
    /* OP_GET of FMI 3.0 Booleans: the bus slice (int) the bool buffer is copied into */
    int *copy_to;
    /* OP_STEP */
    double hs;                   /* the step: multiple x h */
    bool *event, *terminate, *early_return;
    double *last_time;
    /* OP_NAN: the unit's Real outputs on the bus */
    const double *values;
} Op;

/* The record, the stop conditions and the progress word (cloop.Spec mirrors this layout). */
typedef struct {
    double t0, h;
    int64_t decimate;
    const void *bus[3];  /* Real, Integer, Boolean bus */
    int64_t nbus[3];     /* their lengths (0: not recorded) */
    void *rec[3];        /* the record arrays: row r of type x at rec[x] + r * stride[x] */
    int64_t stride[3];   /* in elements */
    int64_t n_stops;
    const int64_t *stop_pos; /* Real bus positions */
    const double *stop_lim;  /* limits (> 0, finite) */
    const int64_t *stop_code; /* the loop's return code of each */
    int64_t *progress;       /* NULL, or [k, unit + 1] written as the loop goes */
} Spec;

static void gather(const Op *op)
{
    int64_t j;
    for (j = 0; j < op->n; ++j) {
        if (op->buf_type == VAL_REAL) {
            double x = ((const double *)op->src)[op->idx[j]];
            if (op->fac != NULL) /* numpy: multiply, then add (no fused multiply-add) */
                x = x * op->fac[j], x = x + op->off[j];
            ((double *)op->buf)[j] = x;
        } else if (op->buf_type == VAL_INT) {
            ((int *)op->buf)[j] = ((const int *)op->src)[op->idx[j]];
        } else {
            ((bool *)op->buf)[j] = ((const int *)op->src)[op->idx[j]] != 0;
        }
    }
}

/* One operation in period k at time t: 0, or the failure code. */
static int run_op(const Op *op, double t)
{
    int s;
    int64_t j;
    if (op->kind == OP_SET || op->kind == OP_GET) {
        if (op->kind == OP_SET && op->idx != NULL)
            gather(op);
        s = op->fmi == 2 ? ((Fmi2Values)op->fn)(op->inst, op->vr, (size_t)op->n, op->buf)
                         : ((Fmi3Values)op->fn)(op->inst, op->vr, (size_t)op->n, op->buf,
                                                (size_t)op->n);
        if (s > 1)
            return op->code + s;
        if (op->copy_to != NULL)
            for (j = 0; j < op->n; ++j)
                op->copy_to[j] = ((const bool *)op->buf)[j] ? 1 : 0;
        return 0;
    }
    if (op->kind == OP_STEP) {
        if (op->fmi == 2) {
            s = ((Fmi2DoStep)op->fn)(op->inst, t, op->hs, 1);
            return s > 1 ? op->code + s : 0;
        }
        s = ((Fmi3DoStep)op->fn)(op->inst, t, op->hs, true, op->event, op->terminate,
                                 op->early_return, op->last_time);
        if (s > 1)
            return op->code + s;
        return *op->terminate ? op->code + 70 + s : 0; /* what 8 = what 1 + 7 */
    }
    { /* OP_NAN: 0 x value sums to a non-zero (NaN) exactly when a value is not finite */
        double acc = 0.0;
        for (j = 0; j < op->n; ++j)
            acc += 0.0 * op->values[j];
        return acc != 0.0 ? op->code : 0;
    }
}

static const size_t VAL_SIZE[3] = {sizeof(double), sizeof(int), sizeof(int)};

/* Periods k0..k1-1; *row_io the next free record row (updated). */
LOOP_EXPORT int cosim_loop(const Op *ops, int64_t n_ops, const Spec *spec, int64_t k0,
                           int64_t k1, int64_t *k_out, int64_t *row_io)
{
    int64_t k, row = *row_io, i, x;
    for (k = k0; k < k1; ++k) {
        const double t = spec->t0 == 0.0 ? (double)k * spec->h : spec->t0 + (double)k * spec->h;
        if (spec->progress != NULL)
            spec->progress[0] = k;
        for (i = 0; i < n_ops; ++i) {
            const Op *op = &ops[i];
            int code;
            if (op->mult != 1 && k % op->mult != 0)
                continue;
            if (spec->progress != NULL)
                spec->progress[1] = op->unit + 1;
            code = run_op(op, t);
            if (code != 0) {
                *k_out = k;
                *row_io = row;
                return code;
            }
        }
        if ((k + 1) % spec->decimate == 0) {
            for (x = 0; x < 3; ++x)
                if (spec->nbus[x] > 0)
                    memcpy((char *)spec->rec[x] + (size_t)(row * spec->stride[x]) * VAL_SIZE[x],
                           spec->bus[x], (size_t)spec->nbus[x] * VAL_SIZE[x]);
            row += 1;
        }
        for (i = 0; i < spec->n_stops; ++i) {
            if (fabs(((const double *)spec->bus[0])[spec->stop_pos[i]]) > spec->stop_lim[i]) {
                *k_out = k;
                *row_io = row;
                return (int)spec->stop_code[i];
            }
        }
    }
    *k_out = k1;
    *row_io = row;
    return -1;
}
