#include "server_config.h"

#ifndef SKETCHFACE_CHARACTERS_DIR
#define SKETCHFACE_CHARACTERS_DIR "characters"
#endif
#ifndef SKETCHFACE_WEB_DIR
#define SKETCHFACE_WEB_DIR "web"
#endif

void sf_server_config_default(sf_server_config *c)
{
    *c = (sf_server_config){
        .listen = "127.0.0.1:8080",
        .characters_dir = SKETCHFACE_CHARACTERS_DIR,
        .web_dir = SKETCHFACE_WEB_DIR,
        .access_log = "-",
        .max_connections = 1024,
        .max_connections_per_ip = 256,
        .max_header_bytes = 16 << 10,
        .max_body_bytes = 1 << 20,
        .max_frame_bytes = 1 << 20,
        .max_output_bytes = 8 << 20,
        .request_timeout_ms = 10000,
        .idle_timeout_ms = 60000,
        .write_timeout_ms = 30000,
        .drain_timeout_ms = 10000,
        .max_sessions = 1000,
        .max_participants = 64,
        .max_session_bytes = 64LL << 20,
        .threads = -1,
        .loops = 1,
    };
}
