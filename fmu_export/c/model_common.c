/* model_common.c - what every model file shares: printf-style logging through ModelLogger
 * (model_log; model_warn: a warning also on stderr). */
#include "model.h"

#include <stdarg.h>
#include <stdio.h>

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
