# Fuzz targets (README "Fuzzing"). In a fuzz build (-Dfuzz=true, clang) each
# links libFuzzer and the `fuzz-*` tests run it for a bounded time on the
# committed seed corpus; in every other build each links replay_main.c and
# the `replay-*` tests run the seed corpus and the regression inputs once.
fs = import('fs')
fuzz_targets = ['proto', 'pose_json', 'http', 'websocket', 'character', 'model_file', 'glb', 'proxy']
fuzz_deps = [server_dep]
fuzz_common = static_library('fuzz_common', 'fuzz_common.c', '../test_util.c',
  c_args : ['-DFUZZ_WEB_DIR="' + meson.project_source_root() / 'web' + '"'],
  include_directories : include_directories('..'),
  dependencies : fuzz_deps)
fuzz_seconds = '8'
foreach t : fuzz_targets
  exe = executable('fuzz_' + t, 'fuzz_' + t + '.c', fuzz ? [] : 'replay_main.c',
    include_directories : include_directories('..'),
    link_with : fuzz_common,
    link_args : fuzz ? ['-fsanitize=fuzzer'] : [],
    dependencies : fuzz_deps)
  inputs = []
  foreach d : ['corpus', 'regressions']
    if fs.is_dir(d / t)
      inputs += meson.current_source_dir() / d / t
    endif
  endforeach
  if fuzz
    test('fuzz-' + t, find_program('bash'),
      args : [files('run_fuzz.sh'), exe, fuzz_seconds] + inputs,
      suite : 'fuzz', timeout : 120)
  else
    test('replay-' + t, exe, args : inputs, suite : 'fuzz', timeout : 120)
  endif
endforeach

# The seed corpus writer (not a test): fuzz_seeds tests/fuzz/corpus
if not fuzz
  executable('fuzz_seeds', 'fuzz_seeds.c',
    include_directories : include_directories('..'),
    link_with : fuzz_common,
    dependencies : fuzz_deps)
endif
