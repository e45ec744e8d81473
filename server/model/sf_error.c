#include "sf_error.h"

#include <stdarg.h>
#include <stdio.h>

sf_code sf_fail(sf_error *err, sf_code code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
        err->code = code;
    }
    return code;
}

const char *sf_code_name(sf_code code)
{
    switch (code) {
    case SF_OK: return "ok";
    case SF_ERR_IO: return "io";
    case SF_ERR_FORMAT: return "format";
    case SF_ERR_INVALID: return "invalid";
    case SF_ERR_CORRUPT: return "corrupt";
    case SF_ERR_NOMEM: return "nomem";
    case SF_ERR_NUMERIC: return "numeric";
    }
    return "unknown";
}
