# The event loop, connections, listeners and limits, the compute pool,
# metrics and the access log. No protocol: listeners are handed theirs.
net_inc = include_directories('.')
net_lib = static_library('sketchface_net',
  'event_loop.c', 'connection.c', 'proxy_protocol.c', 'server.c', 'server_config.c', 'metrics.c',
  'compute_pool.c', 'access_log.c',
  c_args : ['-DSKETCHFACE_CHARACTERS_DIR="' + characters_dir + '"',
            '-DSKETCHFACE_WEB_DIR="' + meson.project_source_root() / 'web' + '"'],
  include_directories : [net_inc, model_inc],
  dependencies : [proto_dep, threads_dep])
net_dep = declare_dependency(link_with : net_lib, include_directories : [net_inc, model_inc],
  dependencies : [proto_dep, threads_dep])
