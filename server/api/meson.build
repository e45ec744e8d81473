# The HTTP API's routes and handlers, and the binary protocol's port.
api_inc = include_directories('.')
api_lib = static_library('sketchface_api',
  'routes.c', 'api_characters.c', 'api_pose.c', 'api_animate.c', 'api_sessions.c', 'api_basis.c', 'api_uploads.c', 'api_health.c',
  'binary_session.c',
  include_directories : api_inc,
  dependencies : [sessions_dep, posing_dep, http_dep])
api_dep = declare_dependency(link_with : api_lib, include_directories : api_inc,
  dependencies : [sessions_dep, posing_dep, http_dep])
