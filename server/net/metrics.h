/* Counters for GET /metrics (Prometheus text format 0.0.4). */
#ifndef SF_METRICS_H
#define SF_METRICS_H

#include <stdint.h>

#include "sketchface_proto.h"

typedef enum sf_route {
    SF_ROUTE_CHARACTERS,  /* GET /v1/characters[/{id}] */
    SF_ROUTE_MESH,        /* GET /v1/characters/{id}/mesh */
    SF_ROUTE_POSE,        /* POST /v1/characters/{id}/pose */
    SF_ROUTE_HEALTHZ,
    SF_ROUTE_METRICS,
    SF_ROUTE_STATIC,      /* files of web/ */
    SF_ROUTE_BINARY,      /* frames on the binary port */
    SF_ROUTE_SESSIONS,    /* /v1/sessions... (the WebSocket upgrade included) */
    SF_ROUTE_OTHER,       /* unknown routes and unparsable requests */
    SF_ROUTE_COUNT
} sf_route;

#define SF_LATENCY_BUCKETS 12
#define SF_STATUS_SLOTS 16
#define SF_STAGE_COUNT 4 /* labelling, completion, mesh, encoding */

typedef struct sf_metrics {
    struct {
        int status[SF_STATUS_SLOTS];
        uint64_t count[SF_STATUS_SLOTS];
        uint64_t latency[SF_LATENCY_BUCKETS + 1]; /* last: +Inf */
        double latency_sum;
        uint64_t latency_count;
    } route[SF_ROUTE_COUNT];
    uint64_t connections_accepted, connections_rejected;
    int connections_open;
    uint64_t bytes_sent;
    uint64_t poses;
    double stage_seconds[SF_STAGE_COUNT];
    /* Session states' pose frames encoded: [0] the full mesh, [1] a pose
     * stream point cloud (each once per state at most, for everyone). */
    uint64_t session_encodes[2];
    uint64_t animation_frames;   /* Draco animation frames encoded for a connection */
    int64_t store_bytes; /* the sessions' database, read at each scrape (0: none) */
    int64_t store_free_bytes; /* free space in its folder, at each scrape (-1: unknown) */
    uint64_t store_failures;  /* its writes failed since start, at each scrape */
} sf_metrics;

void sf_metrics_request(sf_metrics *m, sf_route r, int status, double seconds);
void sf_metrics_stages(sf_metrics *m, const double seconds[SF_STAGE_COUNT]);

/* Append the Prometheus text exposition. */
void sf_metrics_render(const sf_metrics *m, sfp_buf *out);

#endif
