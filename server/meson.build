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

# The server's layers, each a library that sees only the headers of the
# layers below it (an include of a layer above does not compile):
#   app.c -> api -> sessions -> http -> net
#                -> posing -> net, formats -> model
threads_dep = dependency('threads')
subdir('net')
subdir('http')
subdir('posing')
subdir('sessions')
subdir('api')
server_dep = api_dep
sketchfaced = executable('sketchfaced', 'tools/sketchfaced.c', 'app.c', dependencies : server_dep,
  install : true)
