# The model library: character loading, training and reconstruction. C11, with
# a thin C++ shim over OpenMesh behind mesh_io.h.
model_inc = include_directories('model')
model_lib = static_library('sketchface_model',
  'model/sf_error.c',
  'model/linalg.c',
  'model/tsv.c',
  'model/mesh_io_openmesh.cpp',
  'model/character.c',
  'model/kmeans.c',
  'model/gmm.c',
  'model/ppca.c',
  'model/mppca.c',
  'model/dual_ppca.c',
  'model/view.c',
  'model/completion.c',
  'model/labeling.c',
  'model/labeling_hmm.c',
  'model/labeling_runs.c',
  'model/labeling_precision.c',
  'model/posing.c',
  'model/model.c',
  'model/model_file.c',
  'model/model_summary.c',
  'model/animation.c',
  include_directories : model_inc,
  dependencies : [openblas_dep, lapacke_dep, openmesh_dep, zlib_dep, m_dep])
model_dep = declare_dependency(link_with : model_lib,
  include_directories : model_inc,
  dependencies : [openblas_dep, lapacke_dep, openmesh_dep, zlib_dep, m_dep])

sketchface_train = executable('sketchface-train', 'tools/sketchface_train.c',
  dependencies : model_dep, install : true)

# Request/response formats shared by the CLI and the server.
# The Draco shim (C++17) sits here too: the server's mesh replies use it.
core_lib = static_library('sketchface_core',
  'formats/pose_json.c', 'formats/mesh_export.c', 'formats/draco_codec.cpp',
  'formats/draco_pose_stream.cpp', 'formats/draco_mesh_template.cpp', 'formats/gltf_export.c', 'formats/glb_container.c',
  'formats/gltf_animation.c', 'formats/keyframes_json.c',
  dependencies : [model_dep, jansson_dep, draco_dep])
core_dep = declare_dependency(link_with : core_lib, include_directories : include_directories('formats'),
  dependencies : [model_dep, jansson_dep, draco_dep])

sketchface_cli = executable('sketchface', 'tools/sketchface.c',
  dependencies : core_dep, install : true)

# Durable shared posing sessions over SQLite.
session_store_lib = static_library('sketchface_store', 'sessions/session_store.c',
  dependencies : [model_dep, sqlite_dep])
session_store_dep = declare_dependency(link_with : session_store_lib,
  include_directories : include_directories('sessions'),
  dependencies : [model_dep, sqlite_dep])

# sketchfaced: the epoll server (HTTP/1.1 + the binary protocol).
server_sources = files(
  'net/event_loop.c', 'net/connection.c', 'net/server.c', 'net/server_config.c',
  'net/metrics.c', 'net/compute_pool.c',
  'net/access_log.c',
  'http/http_session.c', 'http/http_request.c', 'http/http_cors.c', 'http/http_negotiate.c',
  'http/static_files.c', 'http/websocket.c',
  'api/routes.c', 'api/api_characters.c', 'api/api_pose.c', 'api/api_animate.c',
  'api/binary_session.c', 'api/api_sessions.c',
  'posing/registry.c', 'posing/pose_service.c', 'posing/pose_frames.c', 'posing/pose_reply_json.c',
  'posing/mesh_formats.c', 'posing/pose_job.c',
  'sessions/session_state.c', 'sessions/session_edit.c', 'sessions/sessions.c',
)
server_inc = include_directories('net', 'http', 'api', 'posing', 'sessions')
threads_dep = dependency('threads')
server_lib = static_library('sketchface_server', server_sources,
  include_directories : server_inc,
  c_args : ['-DSKETCHFACE_CHARACTERS_DIR="' + characters_dir + '"',
            '-DSKETCHFACE_WEB_DIR="' + meson.project_source_root() / 'web' + '"'],
  dependencies : [core_dep, proto_dep, http_parser_dep, session_store_dep, wslay_dep, crypto_dep,
                  threads_dep])
server_dep = declare_dependency(link_with : server_lib, include_directories : server_inc,
  dependencies : [core_dep, proto_dep, http_parser_dep, session_store_dep, wslay_dep, crypto_dep,
                  threads_dep])
sketchfaced = executable('sketchfaced', 'tools/sketchfaced.c', 'app.c', dependencies : server_dep,
  install : true)
