# libsketchface-client (blocking C client for studio tools, lib/) and the
# sketchface-client CLI (tools/). The load generator built on it is in bench/,
# its self-check in tests/.
# The library needs only the protocol codec, libc, http-parser, jansson and,
# for sessions over WebSocket, libwslay and libcrypto (SHA-1, base64);
# the CLI also links core_dep for Draco decoding (OBJ output).
client_lib = static_library('sketchface-client',
  'lib/sfc_error.c',
  'lib/sfc_arena.c',
  'lib/sfc_socket.c',
  'lib/sfc_transport_binary.c',
  'lib/sfc_transport_http.c',
  'lib/sfc_characters.c',
  'lib/sfc_request_json.c',
  'lib/sfc_client.c',
  'lib/sfc_session.c',
  'lib/sfc_utf8.c',
  dependencies : [proto_dep, http_parser_dep, jansson_dep, wslay_dep, crypto_dep])
client_dep = declare_dependency(link_with : client_lib,
  include_directories : include_directories('lib'),
  dependencies : [proto_dep, http_parser_dep, jansson_dep, wslay_dep, crypto_dep])

sketchface_client_cli = executable('sketchface-client', 'tools/sketchface_client_cli.c',
  'tools/sketchface_client_session.c',
  dependencies : [client_dep, core_dep, cli_dep], install : true)
