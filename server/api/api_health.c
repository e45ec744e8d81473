/* GET /healthz and /metrics: what a load balancer and a scraper ask. */
#include <jansson.h>
#include <stdio.h>

#include "api.h"
#include "http_request.h"
#include "registry.h"
#include "server.h"
#include "sessions.h"

/* 200 {"status": "ok", "characters", "failed", "storage", ...}; 503 while
 * draining, or when the sessions' store can't take edits (a write failed
 * and none has since, or its disk is nearly full): a balancer then sends
 * new sessions elsewhere. */
void sf_api_healthz(sf_conn *c, sf_http_request *r)
{
    if (c->srv->draining) {
        sf_http_respond_error(c, r, 503, "draining", "the server is shutting down");
        return;
    }
    const sf_registry *reg = c->srv->registry;
    json_t *failed = json_array();
    for (int i = 0; i < reg->n_status; i++)
        if (atomic_load(&reg->status[i]->state) == SF_CHARACTER_FAILED)
            json_array_append_new(failed, json_string(reg->status[i]->id));
    int ok = 1;
    json_t *storage = NULL;
    if (c->srv->sessions) {
        char why[512];
        int64_t free_bytes;
        uint64_t failures;
        ok = sf_sessions_storage(c->srv->sessions, why, sizeof why, &free_bytes, &failures);
        storage = json_pack("{s:b, s:I, s:I}", "ok", ok, "free_bytes", (json_int_t)free_bytes,
                            "write_failures", (json_int_t)failures);
        if (!ok)
            json_object_set_new(storage, "error", json_string(why));
    }
    json_t *doc = json_pack("{s:s, s:i, s:o, s:s*}", "status", ok ? "ok" : "storage failing",
                            "characters", reg->n, "failed", failed, "instance",
                            c->srv->cfg.instance_name);
    if (doc && storage)
        json_object_set_new(doc, "storage", storage);
    else
        json_decref(storage);
    if (doc && c->srv->cfg.loops > 1) /* which loop answered (--loops) */
        json_object_set_new(doc, "loop", json_integer(c->srv->loop_index));
    sf_http_respond_json(c, r, ok ? 200 : 503, doc);
}

void sf_api_metrics(sf_conn *c, sf_http_request *r)
{
    sfp_buf text = {0};
    if (c->srv->sessions) { /* read when scraped, not on every edit */
        char why[512];
        c->srv->metrics.store_bytes = sf_sessions_store_bytes(c->srv->sessions);
        sf_sessions_storage(c->srv->sessions, why, sizeof why, &c->srv->metrics.store_free_bytes,
                            &c->srv->metrics.store_failures);
    }
    sf_metrics_render(&c->srv->metrics, &text);
    if (text.failed)
        sf_http_respond_error(c, r, 503, "out of memory", "");
    else
        sf_http_respond(c, r, 200, "text/plain; version=0.0.4", text.data, text.len, NULL);
    sfp_buf_free(&text);
}
