# Request/response formats shared by the CLI and the server.
# The Draco shim (C++17) sits here too: the server's mesh replies use it.
core_lib = static_library('sketchface_core',
  'pose_json.c', 'keyframes_json.c', 'mesh_export.c', 'gltf_export.c', 'glb_container.c',
  'gltf_animation.c', 'gltf_plain.c', 'basis_glb.c', 'draco_codec.cpp', 'draco_pose_stream.cpp',
  'draco_mesh_template.cpp',
  dependencies : [model_dep, jansson_dep, draco_dep, meshopt_dep])
core_dep = declare_dependency(link_with : core_lib, include_directories : include_directories('.'),
  dependencies : [model_dep, jansson_dep, draco_dep, meshopt_dep])
