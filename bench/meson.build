# Synthetic strokes and the benchmark's stroke sets, shared by the tests and
# the studies: the code is the tests' (tests/support), the library is
# declared here because meson reads bench/ before tests/.
test_support_inc = include_directories('../tests/support')
test_support_lib = static_library('test_support',
  '../tests/support/synthetic_strokes.c', '../tests/support/stroke_sets.c',
  include_directories : test_support_inc,
  dependencies : model_dep)
test_support_dep = declare_dependency(link_with : test_support_lib,
  include_directories : test_support_inc, dependencies : model_dep)

# Benchmarks and accuracy studies; bench/run.sh runs them and prints figures.
# The leave-one-out folds, the baselines and one fold of the stroke study.
bench_lib = static_library('bench_support', 'baselines.c', 'stroke_study.c',
  dependencies : test_support_dep)
bench_dep = declare_dependency(link_with : bench_lib, dependencies : test_support_dep)
sketchface_loo = executable('sketchface-loo', 'loo.c', dependencies : bench_dep)
sketchface_strokes = executable('sketchface-strokes', 'stroke_eval.c', dependencies : bench_dep)
sketchface_pose_bench = executable('sketchface-pose-bench', 'pose_bench.c',
  dependencies : test_support_dep)
sketchface_draco = executable('sketchface-draco', 'draco_tradeoff.c', dependencies : core_dep)
sketchface_stream_encode = executable('sketchface-stream-encode', 'stream_encode.c',
  dependencies : core_dep)
sketchface_serial_bound = executable('sketchface-serial-bound', 'serial_bound.c',
  dependencies : [test_support_dep, core_dep])
# The issue-7 suite (bench/run.sh): the benchmark's pose requests as JSON
# lines, Draco's own encode time (the ceiling), a subdivided character.
sketchface_bench_requests = executable('sketchface-bench-requests', 'bench_requests.c',
  dependencies : test_support_dep)
sketchface_draco_ceiling = executable('sketchface-draco-ceiling', 'draco_ceiling.cpp',
  dependencies : [core_dep, draco_dep])
sketchface_subdivide = executable('sketchface-subdivide', 'subdivide.c', dependencies : model_dep)
# Shared-session fan-out over WebSocket (bench/fanout.sh runs it).
sketchface_fanout = executable('sketchface-fanout', 'fanout.c',
  dependencies : [client_dep, jansson_dep])
# The load generator (closed and open loop, HTTP and binary) on the C client.
sketchface_load = executable('sketchface-load', 'sketchface_load.c',
  dependencies : [client_dep, http_parser_dep, m_dep, cli_dep], install : true)
# Local control (issue 17): one stroke's reach, one-sided poses, whole sketches.
sketchface_locality = executable('sketchface-locality', 'locality.c', dependencies : bench_dep)
# The region model on faces no example shows (issue 17): parts of three examples.
sketchface_combinations = executable('sketchface-combinations', 'combinations.c',
  dependencies : bench_dep)
# How accuracy follows the number of example poses (issue 19).
sketchface_pose_count = executable('sketchface-pose-count', 'pose_count.c', dependencies : bench_dep)
