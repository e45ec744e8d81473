# Each layer is a folder and a library (see docs/architecture.md).
# The command-line tools' shared conventions (usage errors: docs/cli.md).
cli_lib = static_library('sketchface_cli', 'tools/cli.c')
cli_dep = declare_dependency(link_with : cli_lib, include_directories : include_directories('tools'))
subdir('model')
sketchface_train = executable('sketchface-train', 'tools/sketchface_train.c',
  c_args : ['-DSKETCHFACE_CHARACTERS_DIR="' + characters_dir + '"'],
  dependencies : [model_dep, cli_dep], install : true)

subdir('formats')
sketchface_cli = executable('sketchface', 'tools/sketchface.c',
  dependencies : [core_dep, cli_dep], install : true)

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
sketchfaced = executable('sketchfaced', 'tools/sketchfaced.c', 'app.c',
  dependencies : [server_dep, cli_dep],
  install : true)
