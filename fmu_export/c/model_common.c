/* model_common.c - what every model file shares: printf-style logging through ModelLogger
 * (model_log; model_warn: a warning also on stderr) and the formatting of reals in messages
 * (model_format_real). */
#include "model.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* x as Python's repr writes it: the shortest digits that read back as x, positional for
 * decimal exponents -4..15 (with ".0" when whole), else "<digits>e<sign><2+ digits>" (whatever
 * exponent width the C library prints: msvcrt's has three digits). */
void model_format_real(char *buf, size_t size, double x)
{
    char sci[40], *e;
    int prec, exp10;
    if (size == 0) return;
    if (isnan(x)) {
        snprintf(buf, size, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(buf, size, x > 0 ? "inf" : "-inf");
        return;
    }
    for (prec = 1; prec <= 17; ++prec) {
        snprintf(sci, sizeof sci, "%.*e", prec - 1, x);
        if (strtod(sci, NULL) == x) break;
    }
    e = strchr(sci, 'e');
    exp10 = atoi(e + 1);
    if (exp10 < -4 || exp10 >= 16) {
        *e = '\0';
        snprintf(buf, size, "%se%c%02d", sci, exp10 < 0 ? '-' : '+', abs(exp10));
        return;
    }
    snprintf(buf, size, "%.*f", prec - 1 - exp10 > 0 ? prec - 1 - exp10 : 0, x);
    if (strchr(buf, '.') == NULL && strlen(buf) + 3 <= size) strcat(buf, ".0");
}

void model_log(const ModelLogger *logger, ModelStatus status, const char *fmt, ...)
{
    char message[1024];
    va_list ap;
    if (logger == NULL || logger->log == NULL) return;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    logger->log(logger->env, status, "", message);
}

void model_warn(const ModelLogger *logger, const char *fmt, ...)
{
    char message[1024];
    va_list ap;
    if (logger == NULL || logger->log == NULL) return;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    logger->log(logger->env, MODEL_WARNING, MODEL_CATEGORY_STDERR, message);
}

ModelStatus model_state_block_zero(const void *data, size_t size, const char *what,
                                   const ModelLogger *logger)
{
    const unsigned char *p = (const unsigned char *)data;
    size_t j;
    for (j = 0; j < size; ++j)
        if (p[j] != 0) {
            model_log(logger, MODEL_ERROR, "state refused: a state before initialization "
                      "carries %s (byte %lu of its block is not zero)", what, (unsigned long)j);
            return MODEL_ERROR;
        }
    return MODEL_OK;
}

ModelStatus model_state_rebuild(void *fresh, size_t size, const ModelValues *values,
                                double start_time, const ModelLogger *logger)
{
    ModelValues scratch = *values;
    memset(fresh, 0, size);
    if (model_initialize(fresh, &scratch, start_time, logger) != MODEL_OK) {
        model_log(logger, MODEL_ERROR, "state refused: its parameters are out of range (see "
                  "the message above)");
        return MODEL_ERROR;
    }
    return MODEL_OK;
}
