/* The PROXY protocol header parser (server/net/proxy_protocol.h), which reads
 * the first bytes of every connection from a trusted proxy under
 * --proxy-protocol. Checked: a header found is no longer than the input,
 * has an address of 4 or 16 bytes unless LOCAL, and every shorter prefix of
 * it asks for more (the answer never depends on where a read ended). */
#include <stdio.h>
#include <stdlib.h>

#include "fuzz_common.h"
#include "proxy_protocol.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    fuzz_init();
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sf_proxy_header h;
    const char *why;
    int r = sf_proxy_header_parse(data, size, &h, &why);
    if (r < 0 && !why[0])
        abort();
    if (r != 1)
        return 0;
    if (h.size > size || h.size > SF_PROXY_MAX_HEADER || (!h.local && h.addr_len != 4 && h.addr_len != 16)) {
        fprintf(stderr, "fuzz_proxy: a header of %zu bytes from %zu\n", h.size, size);
        abort();
    }
    for (size_t k = 0; k < h.size; k++) {
        sf_proxy_header p;
        if (sf_proxy_header_parse(data, k, &p, &why) != 0) {
            fprintf(stderr, "fuzz_proxy: the %zu-byte prefix of a %zu-byte header is not 'more'\n", k,
                    h.size);
            abort();
        }
    }
    return 0;
}
