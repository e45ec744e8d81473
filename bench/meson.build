# Benchmarks and accuracy studies; bench/run.sh runs them and prints figures.
sketchface_loo = executable('sketchface-loo', 'loo.c', dependencies : model_dep)
