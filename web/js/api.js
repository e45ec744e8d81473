// A call to the sketchface HTTP API: the reply, or an Error whose message is
// the server's JSON error and detail (status set), or that says the server
// cannot be reached (offline set).
export async function api(path, options = {}) {
  let reply;
  try {
    reply = await fetch(path, options);
  } catch (e) {
    throw Object.assign(new Error('cannot reach the sketchface server (' + e.message + ')'), { offline: true });
  }
  if (!reply.ok) {
    let detail = reply.statusText;
    try {
      const body = await reply.json();
      detail = body.detail ? `${body.error}: ${body.detail}` : body.error || detail;
    } catch { /* not JSON */ }
    throw Object.assign(new Error(detail), { status: reply.status });
  }
  return reply;
}
