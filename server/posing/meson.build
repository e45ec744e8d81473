# Characters in memory, posing for both transports, jobs on the pool,
# mesh formats.
posing_inc = include_directories('.')
posing_lib = static_library('sketchface_posing',
  'registry.c', 'pose_service.c', 'pose_frames.c', 'pose_reply_json.c', 'mesh_formats.c',
  'pose_job.c', 'basis_cache.c', 'character_upload.c',
  include_directories : posing_inc,
  dependencies : [net_dep, core_dep])
posing_dep = declare_dependency(link_with : posing_lib, include_directories : posing_inc,
  dependencies : [net_dep, core_dep])
