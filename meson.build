project('sketchface', ['c', 'cpp'],
  version : '0.1.0',
  license : 'MIT',
  meson_version : '>= 1.0',
  default_options : [
    'c_std=c11',
    'cpp_std=c++17',
    'warning_level=2',        # -Wall -Wextra
    'buildtype=debugoptimized',
  ])

add_project_arguments('-D_POSIX_C_SOURCE=200809L', language : 'c')

cc = meson.get_compiler('c')
m_dep = cc.find_library('m')
openblas_dep = dependency('openblas')
lapacke_dep = dependency('lapacke')
openmesh_dep = dependency('openmesh')
draco_dep = dependency('draco')
zlib_dep = dependency('zlib')
jansson_dep = dependency('jansson')
sqlite_dep = dependency('sqlite3')
wslay_dep = cc.find_library('wslay') # Debian ships no .pc for it
crypto_dep = dependency('libcrypto')
http_parser_dep = cc.find_library('http_parser')
cmocka_dep = dependency('cmocka', required : get_option('tests'))

characters_dir = meson.project_source_root() / 'characters'

subdir('proto')
subdir('server')
subdir('client_c')
subdir('web')
subdir('bench')
subdir('tests')
subdir('deploy')
