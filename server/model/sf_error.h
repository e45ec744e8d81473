/* Error reporting for the model library, in the spirit of SQLite: every
 * fallible call returns an sf_code and, when given an sf_error, leaves a
 * human-readable message there (naming file and line where there is one). */
#ifndef SF_ERROR_H
#define SF_ERROR_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum sf_code {
    SF_OK = 0,
    SF_ERR_IO,       /* a file could not be opened or read/written */
    SF_ERR_FORMAT,   /* input text/mesh is malformed */
    SF_ERR_INVALID,  /* an argument or input value is out of range */
    SF_ERR_CORRUPT,  /* a model file failed its checksum or structure checks */
    SF_ERR_NOMEM,    /* allocation failed */
    SF_ERR_NUMERIC   /* a factorisation failed (singular, not positive definite) */
} sf_code;

typedef struct sf_error {
    sf_code code;
    char message[512];
} sf_error;

/* Record an error (printf-style) and return its code; err may be NULL. */
sf_code sf_fail(sf_error *err, sf_code code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Short name of a code, e.g. "corrupt". */
const char *sf_code_name(sf_code code);

#ifdef __cplusplus
}
#endif

#endif
