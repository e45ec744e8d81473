# libsketchface-client (blocking C client for studio tools), the
# sketchface-client CLI and the sketchface-load load generator.
# The library needs only the protocol codec, libc, http-parser, jansson and,
# for sessions over WebSocket, libwslay and libcrypto (SHA-1, base64);
# the CLI also links core_dep for Draco decoding (OBJ output).
client_lib = static_library('sketchface-client',
  'sfc_error.c',
  'sfc_arena.c',
  'sfc_socket.c',
  'sfc_transport_binary.c',
  'sfc_transport_http.c',
  'sfc_characters.c',
  'sfc_request_json.c',
  'sfc_client.c',
  'sfc_session.c',
  'sfc_utf8.c',
  dependencies : [proto_dep, http_parser_dep, jansson_dep, wslay_dep, crypto_dep])
client_dep = declare_dependency(link_with : client_lib,
  include_directories : include_directories('.'),
  dependencies : [proto_dep, http_parser_dep, jansson_dep, wslay_dep, crypto_dep])

sketchface_client_cli = executable('sketchface-client', 'sketchface_client_cli.c',
  'sketchface_client_session.c',
  dependencies : [client_dep, core_dep], install : true)

sketchface_load = executable('sketchface-load', 'sketchface_load.c',
  dependencies : [client_dep, http_parser_dep, m_dep], install : true)

# A by-hand check of the library against a scripted fake server (and, with
# --live HTTP_PORT BINARY_PORT, a running sketchfaced); not in the test suite.
sfc_selfcheck = executable('sfc-selfcheck', 'sfc_selfcheck.c',
  dependencies : client_dep, install : false)
