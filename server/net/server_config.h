/* Everything configurable about sketchfaced, with the defaults documented
 * in README.md ("Limits"). */
#ifndef SF_SERVER_CONFIG_H
#define SF_SERVER_CONFIG_H

#include <stddef.h>


/* An address block, e.g. 10.0.0.0/8 or fd00::/8 (IPv4 in 4 bytes). */
typedef struct sf_cidr {
    unsigned char addr[16];
    int len, bits;
} sf_cidr;

#define SF_MAX_TRUSTED_PROXIES 16

/* --proxy-protocol http|binary|all */
enum { SF_PROXY_ON_HTTP = 1, SF_PROXY_ON_BINARY = 2 };

typedef struct sf_server_config {
    const char *listen;          /* HTTP, "127.0.0.1:8080" */
    const char *listen_binary;   /* binary protocol port, NULL: none */
    const char *characters_dir;
    const char *models_dir;      /* model file cache, NULL: train at start-up */
    const char *web_dir;         /* static files served at / */
    const char *access_log;      /* "-" stderr, a path, or "off" */
    int max_connections;         /* over it: 503 (binary: error frame) */
    int max_connections_per_ip;  /* over it: 429 */
    size_t max_header_bytes;     /* request line + headers: 431 */
    size_t max_body_bytes;       /* HTTP body: 413 (411 without a length) */
    size_t max_upload_bytes;     /* a character upload's body (POST /v1/characters): 413 */
    const char *admin_token;     /* uploads and deletes from beyond loopback present it as
                                    "Authorization: Bearer TOKEN"; NULL: loopback only */
    size_t max_frame_bytes;      /* binary payload: error 413 */
    size_t max_output_bytes;     /* replies queued per connection before it stops reading */
    int request_timeout_ms;      /* first byte to complete request: 408 */
    int idle_timeout_ms;         /* keep-alive connection with nothing to do */
    int write_timeout_ms;        /* reply bytes pending without progress */
    int drain_timeout_ms;        /* after SIGTERM, in-flight work gets this long */
    const char *data_dir;        /* sessions database folder, NULL: the per-user default */
    int max_sessions;            /* open sessions: 503 beyond */
    int max_participants;        /* WebSocket clients per session: 503 beyond */
    long long max_session_bytes; /* edit log bytes a session may hold: 507 beyond */
    const char *instance_name;   /* X-Sketchface-Instance and /healthz, NULL: none */
    const char *cors_origins;    /* other origins allowed, comma-separated ("*": any); NULL: none */
    /* --trusted-proxy: peers whose connections are not counted per address;
     * a request through them counts against its client's address, the
     * right-most X-Forwarded-For entry not itself trusted. */
    sf_cidr trusted_proxies[SF_MAX_TRUSTED_PROXIES];
    int n_trusted_proxies;
    int proxy_protocol;          /* SF_PROXY_ON_*: the ports whose connections from the trusted
                                    proxies begin with a PROXY protocol header (v1 or v2) */
    const char *server_names;    /* --server-name: Host names answered, comma-separated ("*":
                                    any); IP addresses and localhost always */
    int threads;                 /* compute threads for posing and encoding; -1: online CPUs */
    int loops;                   /* event loops sharing the ports (SO_REUSEPORT), each posing on
                                    its own thread; 1: one loop and the compute pool */
    int loops_handoff;           /* --loops: loop 0 accepts and deals the connections round-robin
                                    to the loops (instead of SO_REUSEPORT's hash) */
} sf_server_config;

void sf_server_config_default(sf_server_config *c);

/* "CIDR[,CIDR...]" (an address alone is all its bits) into c's trusted
 * proxies; 0, or -1 with what is wrong in why (cap bytes). */
int sf_trusted_proxies_parse(sf_server_config *c, const char *spec, char *why, size_t cap);

/* Whether a request's Host (a name or address, perhaps with a port) is one
 * this server answers: an IP address, localhost (or a *.localhost name),
 * or one of c->server_names. */
int sf_host_allowed(const sf_server_config *c, const char *host);

/* Whether addr (len 4 or 16 bytes) lies in one of c's trusted proxies. */
int sf_trusted_proxy(const sf_server_config *c, const unsigned char *addr, int len);

#endif
