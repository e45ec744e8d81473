project('sketchface', ['c', 'cpp'],
  version : '0.1.0',
  license : 'MIT',
  meson_version : '>= 1.0',
  default_options : [
    'c_std=c11',
    'cpp_std=c++17',
    'warning_level=2',        # -Wall -Wextra
    'buildtype=debugoptimized',
    'b_pie=true',
  ])

add_project_arguments('-D_POSIX_C_SOURCE=200809L', language : 'c')
# Every tool's --version (docs/cli.md).
add_project_arguments('-DSKETCHFACE_VERSION="' + meson.project_version() + '"',
                      language : ['c', 'cpp'])

# Hardening (SECURITY.md): stack protector, full RELRO, PIE (b_pie above), no
# format string from a variable. FORTIFY needs optimisation, and is left out
# of sanitizer builds, whose interceptors do the checking.
fuzz = get_option('fuzz')
add_project_arguments('-fstack-protector-strong', '-Wformat=2', '-Wformat-security',
                      language : ['c', 'cpp'])
add_project_link_arguments('-Wl,-z,relro,-z,now', language : ['c', 'cpp'])
if get_option('optimization') not in ['0', 'g'] and get_option('b_sanitize') == 'none' and not fuzz
  add_project_arguments('-U_FORTIFY_SOURCE', '-D_FORTIFY_SOURCE=2', language : ['c', 'cpp'])
endif
if get_option('b_sanitize').contains('undefined')
  # GCC leaves this check out of -fsanitize=undefined (clang has it): a
  # float converted to an integer it does not fit (a fuzzer found one).
  add_project_arguments('-fsanitize=float-cast-overflow', language : ['c', 'cpp'])
  add_project_link_arguments('-fsanitize=float-cast-overflow', language : ['c', 'cpp'])
endif
if fuzz
  # Coverage for libFuzzer in every library; the targets link -fsanitize=fuzzer.
  add_project_arguments('-fsanitize=fuzzer-no-link', language : ['c', 'cpp'])
endif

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
# libmeshoptimizer-dev ships no .pc either; its header is C.
meshopt_dep = cc.find_library('meshoptimizer', has_headers : ['meshoptimizer.h'])
tinygltf_dep = dependency('tinygltf') # Debian's shared build: the glTF importer
cmocka_dep = dependency('cmocka', required : get_option('tests'))

characters_dir = meson.project_source_root() / 'characters'

subdir('proto')
subdir('server')
if fuzz # a fuzz build builds only what the targets need
  subdir('tests/fuzz')
  subdir_done()
endif
subdir('client_c')
subdir('web')
subdir('bench')
subdir('tests')
subdir('deploy')
