# HTTP/1.1 (libhttp-parser) and WebSocket (wslay) on net's connections,
# negotiation, CORS, static files.
http_inc = include_directories('.')
formats_headers = include_directories('../formats') # media_types.h only
http_lib = static_library('sketchface_http',
  'http_session.c', 'http_framing.c', 'http_request.c', 'http_cors.c', 'http_negotiate.c', 'static_files.c',
  'websocket.c',
  include_directories : [http_inc, formats_headers],
  dependencies : [net_dep, http_parser_dep, jansson_dep, wslay_dep, crypto_dep])
http_dep = declare_dependency(link_with : http_lib, include_directories : http_inc,
  dependencies : [net_dep, http_parser_dep, jansson_dep, wslay_dep, crypto_dep])
