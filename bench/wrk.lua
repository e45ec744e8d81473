-- wrk script for bench/: plain GETs of the URL (wrk's static request, no Lua
-- per request); done() prints one line "WRK_JSON {...}" for bench/lib.sh.
-- bench/wrk_pose.lua loads it for the same summary.
--   wrk -s bench/wrk.lua URL
function done(summary, latency, requests)
  local e = summary.errors
  local secs = summary.duration / 1e6
  io.write(string.format('WRK_JSON {"requests":%d,"elapsed_s":%.3f,"req_per_s":%.1f,' ..
    '"errors":%d,"errors_by_kind":{"connect":%d,"read":%d,"write":%d,"status":%d,"timeout":%d},' ..
    '"latency_ms":{"p50":%.3f,"p90":%.3f,"p99":%.3f,"max":%.3f},"bytes_received":%d,' ..
    '"bytes_per_reply":%d}\n',
    summary.requests, secs, summary.requests / secs,
    e.connect + e.read + e.write + e.status + e.timeout, e.connect, e.read, e.write, e.status,
    e.timeout, latency:percentile(50) / 1e3, latency:percentile(90) / 1e3,
    latency:percentile(99) / 1e3, latency.max / 1e3, summary.bytes,
    summary.requests > 0 and math.floor(summary.bytes / summary.requests) or 0))
end
