# Benchmarks and accuracy studies; bench/run.sh runs them and prints figures.
# Shared with the tests: synthetic strokes and the baselines.
bench_lib = static_library('bench_support', 'synthetic_strokes.c', 'baselines.c', 'stroke_study.c',
  'stroke_sets.c',
  dependencies : model_dep)
bench_inc = include_directories('.')
sketchface_loo = executable('sketchface-loo', 'loo.c', link_with : bench_lib,
  dependencies : model_dep)
sketchface_strokes = executable('sketchface-strokes', 'stroke_eval.c',
  link_with : bench_lib, dependencies : model_dep)
sketchface_pose_bench = executable('sketchface-pose-bench', 'pose_bench.c',
  link_with : bench_lib, dependencies : model_dep)
sketchface_draco = executable('sketchface-draco', 'draco_tradeoff.c', dependencies : core_dep)
sketchface_stream_encode = executable('sketchface-stream-encode', 'stream_encode.c',
  dependencies : core_dep)
sketchface_serial_bound = executable('sketchface-serial-bound', 'serial_bound.c',
  link_with : bench_lib, dependencies : core_dep)
# The issue-7 suite (bench/run.sh): the benchmark's pose requests as JSON
# lines, Draco's own encode time (the ceiling), a subdivided character.
sketchface_bench_requests = executable('sketchface-bench-requests', 'bench_requests.c',
  link_with : bench_lib, dependencies : model_dep)
sketchface_draco_ceiling = executable('sketchface-draco-ceiling', 'draco_ceiling.cpp',
  dependencies : [core_dep, draco_dep])
sketchface_subdivide = executable('sketchface-subdivide', 'subdivide.c', dependencies : model_dep)
# Shared-session fan-out over WebSocket (bench/fanout.sh runs it).
sketchface_fanout = executable('sketchface-fanout', 'fanout.c',
  dependencies : [client_dep, jansson_dep])
# The load generator (closed and open loop, HTTP and binary) on the C client.
sketchface_load = executable('sketchface-load', 'sketchface_load.c',
  dependencies : [client_dep, http_parser_dep, m_dep], install : true)
