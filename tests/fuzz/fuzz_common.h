/* Shared by the fuzz targets: a tiny synthetic character (tests/test_util.c)
 * trained once per process, and a server around it with no socket at all —
 * requests go in and replies come out through sf_conn_pump. */
#ifndef SF_FUZZ_COMMON_H
#define SF_FUZZ_COMMON_H

#include <stddef.h>
#include <stdint.h>

#include "model.h"
#include "server.h"

/* The entry points every target defines (libFuzzer's, or replay_main.c's). */
int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Every target's first call: one BLAS thread, as sketchfaced runs (idle
 * BLAS threads spinning on 2 cores cost most of an input's time). */
void fuzz_init(void);

/* A private temporary folder, removed at exit. */
const char *fuzz_temp_dir(void);

/* The trained tiny character (id "tiny"); aborts if it can't be made. */
const sf_model *fuzz_model(void);

/* A server holding only the tiny character, its sessions database in the
 * temporary folder, no listener and no access log. */
sf_server *fuzz_server(void);
/* The protocols sketchfaced's listeners speak, for sf_conn_new_detached. */
extern const sf_service fuzz_http_service, fuzz_binary_service;

/* One request-reply exchange on a fresh HTTP connection; the connection is
 * freed. Returns what the server wrote (caller frees with sfp_buf_free). */
sfp_buf fuzz_http_exchange(const void *request, size_t len);

/* Delete every session (through the API), so each input starts alike. */
void fuzz_delete_sessions(void);

/* The end of an input on connection c: print what the server said when
 * FUZZ_SHOW is set (for looking at seeds), free out and c (a WebSocket
 * participant leaves as a closing client would), and delete the sessions. */
void fuzz_end_input(sf_conn *c, sfp_buf *out);

/* The LLVMFuzzerInitialize of the targets that need only fuzz_init and the
 * server. */
#define FUZZ_INITIALIZE_WITH_SERVER                                              \
    int LLVMFuzzerInitialize(int *argc, char ***argv)                            \
    {                                                                            \
        (void)argc;                                                              \
        (void)argv;                                                              \
        fuzz_init();                                                             \
        fuzz_server();                                                           \
        return 0;                                                                \
    }

#endif
