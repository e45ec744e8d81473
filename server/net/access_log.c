#include "access_log.h"

#include <errno.h>
#include <string.h>
#include <time.h>

#include "server.h"

FILE *sf_access_log_open(const char *spec, sf_error *err)
{
    if (!spec || strcmp(spec, "off") == 0)
        return NULL;
    if (strcmp(spec, "-") == 0)
        return stderr;
    FILE *f = fopen(spec, "a");
    if (!f)
        sf_fail(err, SF_ERR_IO, "%s: cannot open the access log: %s", spec, strerror(errno));
    else
        setvbuf(f, NULL, _IOLBF, 0);
    return f;
}

void sf_access_log_close(FILE *log)
{
    if (log && log != stderr)
        fclose(log);
}

void sf_access_log(const sf_conn *c, const char *method, const char *target, size_t target_len,
                   int status, size_t bytes, double seconds)
{
    FILE *log = c->srv->access_log;
    if (!log)
        return;
    char when[32];
    time_t t = time(NULL);
    struct tm tm;
    strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", gmtime_r(&t, &tm));
    /* Targets are logged as received but clipped and with control bytes
     * replaced, so a hostile URL can't forge log lines. */
    char safe[256];
    size_t n = target_len < sizeof safe - 1 ? target_len : sizeof safe - 1;
    for (size_t i = 0; i < n; i++)
        safe[i] = (unsigned char)target[i] < 0x20 || target[i] == 0x7f || target[i] == '"'
                      ? '?' : target[i];
    safe[n] = 0;
    fprintf(log, "%s %s \"%s %s\" %d %zu %.3fms\n", when, c->peer, method, safe, status, bytes,
            seconds * 1e3);
}
