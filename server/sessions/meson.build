# Durable shared posing sessions over SQLite: the store on its own (the
# tests use it alone), then the sessions' core.
session_store_lib = static_library('sketchface_store', 'session_store.c',
  dependencies : [model_dep, sqlite_dep])
session_store_dep = declare_dependency(link_with : session_store_lib,
  include_directories : include_directories('.'),
  dependencies : [model_dep, sqlite_dep])
sessions_lib = static_library('sketchface_sessions',
  'session_state.c', 'session_edit.c', 'sessions.c',
  dependencies : [session_store_dep, posing_dep, http_dep])
sessions_dep = declare_dependency(link_with : sessions_lib,
  dependencies : [session_store_dep, posing_dep, http_dep])
