# The binary protocol codec (PROTOCOL.md): pure C11, shared by the server and
# the C client.
sketchface_proto = static_library('sketchface_proto', 'sketchface_proto.c')
proto_dep = declare_dependency(
  link_with : sketchface_proto,
  include_directories : include_directories('.'))
