/* model_shim.c - test-only driver of a model file (fmu_export/c/model.h) through ctypes: the
 * value arrays at their start values, get/set by index, initialize and step with the log
 * captured into a caller's buffer (model_common.c's model_log and model_warn reach the
 * shim's logger), so the model file is tested without the FMI glue. */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#if defined(_WIN32)
#define SHIM_EXPORT __declspec(dllexport)
#else
#define SHIM_EXPORT
#endif

typedef struct {
    char *buf;
    size_t cap;
    int count;
} Capture;

static void capture_log(void *env, ModelStatus status, const char *category,
                        const char *message)
{
    Capture *c = (Capture *)env;
    size_t used = strlen(c->buf);
    (void)status;
    (void)category;
    if (used + 2 < c->cap)
        snprintf(c->buf + used, c->cap - used, "%s\n", message);
    c->count++;
}

SHIM_EXPORT size_t mshim_values_size(void)
{
    return sizeof(ModelValues);
}

SHIM_EXPORT size_t mshim_data_size(void)
{
    return model_data_size();
}

SHIM_EXPORT void mshim_values_start(ModelValues *v)
{
    int i;
    memset(v, 0, sizeof *v);
    for (i = 0; i < MODEL_N_REAL; ++i)
        v->real[i] = MODEL_REAL_START[i];
    for (i = 0; i < MODEL_N_INTEGER; ++i)
        v->integer[i] = MODEL_INTEGER_START[i];
    for (i = 0; i < MODEL_N_BOOLEAN; ++i)
        v->boolean[i] = MODEL_BOOLEAN_START[i];
    for (i = 0; i < MODEL_N_STRING; ++i) {
        strncpy(v->string[i], MODEL_STRING_START[i], MODEL_STRING_CAPACITY - 1);
        v->string[i][MODEL_STRING_CAPACITY - 1] = '\0';
    }
}

SHIM_EXPORT void mshim_set_real(ModelValues *v, int index, double x)
{
    v->real[index] = x;
}

SHIM_EXPORT int mshim_set_string(ModelValues *v, int index, const char *x)
{
    if (strlen(x) >= MODEL_STRING_CAPACITY)
        return 1;
    strcpy(v->string[index], x);
    return 0;
}

SHIM_EXPORT double mshim_get_real(const ModelValues *v, int index)
{
    return v->real[index];
}

SHIM_EXPORT int mshim_get_integer(const ModelValues *v, int index)
{
    return v->integer[index];
}

SHIM_EXPORT int mshim_initialize(void *data, ModelValues *v, double t, char *buf, size_t cap)
{
    Capture c;
    ModelLogger logger;
    c.buf = buf;
    c.cap = cap;
    c.count = 0;
    buf[0] = '\0';
    logger.log = capture_log;
    logger.env = &c;
    memset(data, 0, model_data_size());
    return (int)model_initialize(data, v, t, &logger);
}

SHIM_EXPORT int mshim_do_step(void *data, ModelValues *v, double t, double h, char *buf,
                              size_t cap)
{
    Capture c;
    ModelLogger logger;
    c.buf = buf;
    c.cap = cap;
    c.count = 0;
    buf[0] = '\0';
    logger.log = capture_log;
    logger.env = &c;
    return (int)model_do_step(data, v, t, h, h, &logger);
}
