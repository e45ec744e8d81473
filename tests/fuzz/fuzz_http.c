/* HTTP request handling without a socket: the input is the byte stream a
 * client sends on one connection (pipelined requests included); it goes
 * through the real parser (http_session.c), router and API handlers of a
 * server holding the tiny character, via sf_conn_pump. Checked: every
 * reply starts with a status line, and each input starts from the same
 * state (sessions it created are deleted). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_common.h"
#include "http_session.h"

FUZZ_INITIALIZE_WITH_SERVER

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sf_server *s = fuzz_server();
    sf_conn *c = sf_conn_new_detached(s, &fuzz_http_service);
    if (!c)
        abort();
    sfp_buf out = {0};
    /* In two writes, split where the first byte says: requests arrive in
     * pieces on a real socket. */
    size_t split = size ? (size_t)data[0] * size / 256 : 0;
    if (sf_conn_pump(c, data, split, &out))
        sf_conn_pump(c, data + split, size - split, &out);
    if (out.len && (out.len < 12 || memcmp(out.data, "HTTP/1.1 ", 9) != 0)) {
        fprintf(stderr, "fuzz_http: a reply without a status line\n");
        abort();
    }
    fuzz_end_input(c, &out);
    return 0;
}
