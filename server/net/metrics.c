#include "metrics.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const double bucket_le[SF_LATENCY_BUCKETS] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                                     0.05,   0.1,   0.25,   0.5,   1.0,  2.5};

static const char *route_name(sf_route r)
{
    static const char *const names[SF_ROUTE_COUNT] = {
        "characters", "mesh", "pose", "healthz", "metrics", "static", "binary", "sessions", "other"};
    return (unsigned)r < SF_ROUTE_COUNT ? names[r] : "other";
}

void sf_metrics_request(sf_metrics *m, sf_route r, int status, double seconds)
{
    if ((unsigned)r >= SF_ROUTE_COUNT)
        r = SF_ROUTE_OTHER;
    __typeof__(m->route[0]) *rt = &m->route[r];
    /* Statuses seen per route are few; the last slot absorbs any overflow. */
    int i = 0;
    while (i < SF_STATUS_SLOTS - 1 && rt->status[i] && rt->status[i] != status)
        i++;
    if (!rt->status[i])
        rt->status[i] = status;
    rt->count[i]++;
    int b = 0;
    while (b < SF_LATENCY_BUCKETS && seconds > bucket_le[b])
        b++;
    rt->latency[b]++;
    rt->latency_sum += seconds;
    rt->latency_count++;
}

void sf_metrics_stages(sf_metrics *m, const double seconds[SF_STAGE_COUNT])
{
    m->poses++;
    for (int s = 0; s < SF_STAGE_COUNT; s++)
        m->stage_seconds[s] += seconds[s];
}

static void put(sfp_buf *out, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put(sfp_buf *out, const char *fmt, ...)
{
    char line[256];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    if (n > 0)
        sfp_put_bytes(out, line, (size_t)n < sizeof line ? (size_t)n : sizeof line - 1);
}

void sf_metrics_render(const sf_metrics *m, sfp_buf *out)
{
    put(out, "# HELP sketchface_requests_total Requests answered, by route and status.\n"
             "# TYPE sketchface_requests_total counter\n");
    for (int r = 0; r < SF_ROUTE_COUNT; r++)
        for (int i = 0; i < SF_STATUS_SLOTS && m->route[r].status[i]; i++)
            put(out, "sketchface_requests_total{route=\"%s\",status=\"%d\"} %llu\n",
                route_name(r), m->route[r].status[i], (unsigned long long)m->route[r].count[i]);
    put(out, "# HELP sketchface_request_duration_seconds Time from a request's first byte to its "
             "reply being queued.\n# TYPE sketchface_request_duration_seconds histogram\n");
    for (int r = 0; r < SF_ROUTE_COUNT; r++) {
        if (!m->route[r].latency_count)
            continue;
        uint64_t cum = 0;
        for (int b = 0; b <= SF_LATENCY_BUCKETS; b++) {
            cum += m->route[r].latency[b];
            if (b < SF_LATENCY_BUCKETS)
                put(out, "sketchface_request_duration_seconds_bucket{route=\"%s\",le=\"%g\"} %llu\n",
                    route_name(r), bucket_le[b], (unsigned long long)cum);
            else
                put(out, "sketchface_request_duration_seconds_bucket{route=\"%s\",le=\"+Inf\"} %llu\n",
                    route_name(r), (unsigned long long)cum);
        }
        put(out, "sketchface_request_duration_seconds_sum{route=\"%s\"} %.6f\n", route_name(r),
            m->route[r].latency_sum);
        put(out, "sketchface_request_duration_seconds_count{route=\"%s\"} %llu\n", route_name(r),
            (unsigned long long)m->route[r].latency_count);
    }
    static const char *const stages[SF_STAGE_COUNT] = {"labelling", "completion", "mesh", "encoding"};
    put(out, "# HELP sketchface_pose_stage_seconds_total Time spent in each posing stage.\n"
             "# TYPE sketchface_pose_stage_seconds_total counter\n");
    for (int s = 0; s < SF_STAGE_COUNT; s++)
        put(out, "sketchface_pose_stage_seconds_total{stage=\"%s\"} %.6f\n", stages[s],
            m->stage_seconds[s]);
    put(out, "# TYPE sketchface_poses_total counter\nsketchface_poses_total %llu\n",
        (unsigned long long)m->poses);
    put(out, "# TYPE sketchface_open_connections gauge\nsketchface_open_connections %d\n",
        m->connections_open);
    put(out, "# TYPE sketchface_connections_accepted_total counter\n"
             "sketchface_connections_accepted_total %llu\n",
        (unsigned long long)m->connections_accepted);
    put(out, "# HELP sketchface_connections_rejected_total Connections refused over a limit.\n"
             "# TYPE sketchface_connections_rejected_total counter\n"
             "sketchface_connections_rejected_total %llu\n",
        (unsigned long long)m->connections_rejected);
    put(out, "# TYPE sketchface_sent_bytes_total counter\nsketchface_sent_bytes_total %llu\n",
        (unsigned long long)m->bytes_sent);
    put(out, "# HELP sketchface_session_mesh_encodes_total Session states' meshes encoded.\n"
             "# TYPE sketchface_session_mesh_encodes_total counter\n"
             "sketchface_session_mesh_encodes_total{mesh=\"full\"} %llu\n"
             "sketchface_session_mesh_encodes_total{mesh=\"stream\"} %llu\n",
        (unsigned long long)m->session_encodes[0], (unsigned long long)m->session_encodes[1]);
    put(out, "# HELP sketchface_animation_frames_total Draco animation frames encoded and queued.\n"
             "# TYPE sketchface_animation_frames_total counter\n"
             "sketchface_animation_frames_total %llu\n",
        (unsigned long long)m->animation_frames);
    if (m->store_bytes > 0) {
        put(out, "# HELP sketchface_store_write_failures_total Writes to the sessions' store that failed.\n"
                 "# TYPE sketchface_store_write_failures_total counter\n"
                 "sketchface_store_write_failures_total %llu\n",
            (unsigned long long)m->store_failures);
        if (m->store_free_bytes >= 0)
            put(out, "# HELP sketchface_store_free_bytes Free space for the sessions' store.\n"
                     "# TYPE sketchface_store_free_bytes gauge\nsketchface_store_free_bytes %lld\n",
                (long long)m->store_free_bytes);
    }
    if (m->store_bytes > 0)
        put(out, "# HELP sketchface_store_bytes The sessions' SQLite database (pages in use x page size).\n"
                 "# TYPE sketchface_store_bytes gauge\nsketchface_store_bytes %lld\n",
            (long long)m->store_bytes);
}
