# Benchmarks and accuracy studies; bench/run.sh runs them and prints figures.
synthetic_strokes_lib = static_library('synthetic_strokes', 'synthetic_strokes.c',
  dependencies : model_dep)
synthetic_strokes_inc = include_directories('.')
sketchface_loo = executable('sketchface-loo', 'loo.c', dependencies : model_dep)
sketchface_strokes = executable('sketchface-strokes', 'stroke_eval.c',
  link_with : synthetic_strokes_lib, dependencies : model_dep)
