# Unit tests (cmocka) and the scikit-learn cross-check, run by `meson test`.
if not cmocka_dep.found()
  subdir_done()
endif

test_util = static_library('test_util', 'test_util.c', dependencies : m_dep)
test_env = ['CMOCKA_MESSAGE_OUTPUT=stdout']
# No test may touch the user's data folder (~/.local/share/sketchface): a
# server some test starts without --data fails at once on this path (a folder
# under a file cannot be made) instead of opening the user's database.
add_test_setup('isolated', is_default : true,
  env : {'SKETCHFACE_DATA' : '/dev/null/tests-give-every-server---data'})
test_args = ['-DCHARACTERS_DIR="' + characters_dir + '"']

foreach t : ['character', 'feature_proposal', 'mixtures', 'model']
  exe = executable('test_' + t, 'test_' + t + '.c',
    c_args : test_args,
    link_with : test_util,
    dependencies : [model_dep, cmocka_dep])
  test(t, exe, env : test_env, timeout : 300)
endforeach

# Synthetic strokes (tests/support) come from test_support_dep, declared in
# bench/meson.build, which meson reads first.
test_posing = executable('test_posing', 'test_posing.c',
  c_args : test_args,
  dependencies : [test_support_dep, core_dep, cmocka_dep])
test('posing', test_posing, env : test_env, timeout : 300)

em_tool = executable('em_tool', 'em_tool.c', dependencies : model_dep)
python_sklearn = find_program('/usr/bin/python3', required : false)
if python_sklearn.found()
  test('crosscheck-sklearn', python_sklearn,
    args : [files('crosscheck_sklearn.py'), em_tool, characters_dir],
    timeout : 300)
endif

test_draco = executable('test_draco', 'test_draco.c',
  c_args : test_args,
  dependencies : [test_support_dep, core_dep, cmocka_dep])
test('draco', test_draco, env : test_env, timeout : 300)

test('cli', find_program('bash'),
  args : [files('cli_test.sh'), meson.project_build_root() / 'server', characters_dir,
          meson.current_source_dir() / 'data'],
  depends : [sketchface_train, sketchface_cli, sketchfaced], timeout : 300)

test_gltf = executable('test_gltf', 'test_gltf.c',
  c_args : test_args,
  dependencies : [core_dep, cmocka_dep])
test('gltf', test_gltf, env : test_env, timeout : 300)
test_gltf_import = executable('test_gltf_import', 'test_gltf_import.c', 'support/draco_glb.cpp',
  c_args : test_args,
  dependencies : [core_dep, cmocka_dep, draco_dep, jansson_dep])
test('gltf-import', test_gltf_import, env : test_env, timeout : 300)

# The protocol codec; --wrap lets the test count and fail the codec's allocations.
test_proto_wrap = ['-Wl,--wrap=malloc', '-Wl,--wrap=realloc']
test_proto_counts = cc.has_multi_link_arguments(test_proto_wrap)
test_proto = executable('test_proto', 'test_proto.c',
  c_args : test_proto_counts ? ['-DCOUNT_ALLOCATIONS'] : [],
  link_args : test_proto_counts ? test_proto_wrap : [],
  dependencies : [proto_dep, cmocka_dep])
test('proto', test_proto, env : test_env, timeout : 120)

# The sessions' edit decoder (bytes in, an edit or an error out).
test_session_edit = executable('test_session_edit', 'test_session_edit.c',
  c_args : test_args,
  dependencies : [server_dep, cmocka_dep])
test('session-edit', test_session_edit, env : test_env, timeout : 120)

# The compute pool (threads beside the event loop).
test_compute_pool = executable('test_compute_pool', 'test_compute_pool.c',
  dependencies : [server_dep, cmocka_dep])
test('compute-pool', test_compute_pool, env : test_env, timeout : 120)

# The server's pure parts: Accept negotiation, the CORS policy, URL decoding,
# a session's state and its blob, the character registry, the PROXY header.
foreach t : ['negotiate', 'cors', 'url', 'session_state', 'registry', 'proxy_protocol']
  exe = executable('test_' + t, 'test_' + t + '.c',
    c_args : test_args,
    link_with : test_util,
    dependencies : [server_dep, cmocka_dep])
  test(t.replace('_', '-'), exe, env : test_env, timeout : t == 'registry' ? 300 : 60)
endforeach

# The real server on loopback ports (Python standard library client).
draco_check = executable('draco_check', 'draco_check.c', dependencies : core_dep)
python3 = find_program('python3')
test('server', python3,
  args : [files('test_server.py'), meson.project_build_root(), characters_dir],
  depends : [sketchfaced, draco_check], timeout : 300, is_parallel : false)
test('loops', python3,
  args : [files('test_loops.py'), meson.project_build_root(), characters_dir],
  depends : [sketchfaced, draco_check], timeout : 120, is_parallel : false)

# A check of the C client library against a scripted fake server (and, with
# --live HTTP_PORT BINARY_PORT, a running sketchfaced); the client suite runs it.
sfc_selfcheck = executable('sfc-selfcheck', 'sfc_selfcheck.c', dependencies : client_dep)

# The C client library, CLI and load generator against the real server.
test('client', find_program('bash'),
  args : [files('client_test.sh'), meson.project_build_root(), characters_dir,
          meson.current_source_dir() / 'data'],
  depends : [sketchfaced, sketchface_client_cli, sketchface_load, sfc_selfcheck],
  timeout : 300, is_parallel : false)

# The C client's WebSocket frame reader against a scripted loopback server.
test_client_ws = executable('test_client_ws', 'test_client_ws.c',
  dependencies : [client_dep, crypto_dep, threads_dep, cmocka_dep])
test('client-ws', test_client_ws, env : test_env, timeout : 60)

# Shared sessions through the C client's WebSocket mode.
test('session-client', find_program('bash'),
  args : [files('session_client_test.sh'), meson.project_build_root(), characters_dir,
          meson.current_source_dir() / 'data'],
  depends : [sketchfaced, sketchface_client_cli],
  timeout : 300, is_parallel : false)

# The session store: round trips, rollback, and durability across kill -9.
test_store = executable('test_store', 'test_store.c',
  dependencies : [session_store_dep, cmocka_dep])
test('store', test_store, env : test_env, timeout : 120)

# Keyframe animation: spline weights, frames, the affine blend and the GLB.
test_animation = executable('test_animation', 'test_animation.c',
  c_args : test_args,
  dependencies : [core_dep, cmocka_dep])
test('animation', test_animation, env : test_env, timeout : 300)

# Shared sessions over WebSocket, with persistence across kill -9.
test('sessions', python3,
  args : [files('test_sessions.py'), meson.project_build_root(), characters_dir],
  depends : [sketchfaced, draco_check], timeout : 300, is_parallel : false)

# The browser client in headless Chromium (node --test + playwright-core from
# node_modules, installed by web/build.sh) against the real server; normal build only.
node = find_program('node', required : false)
if node.found() and get_option('b_sanitize') == 'none'
  test('browser', node,
    args : ['--test', files('browser/client.test.mjs', 'browser/features.test.mjs')],
    env : {'SKETCHFACED' : sketchfaced.full_path(), 'SKETCHFACE_CHARACTERS' : characters_dir,
           'SKETCHFACE_WEB' : meson.project_source_root() / 'web',
           'SKETCHFACE_ARTIFACTS' : meson.project_source_root() / 'tests' / 'artifacts'},
    depends : sketchfaced, timeout : 300, is_parallel : false)
endif

# Deployment, hostile load, crash safety and soak (tests/deploy/): load and
# timing suites, run once, in the normal build (a sanitizer build would only
# rerun them with their checks loosened: 5x slower restarts, ASan's
# quarantine keeping up to 256 MiB of freed memory resident).
if get_option('b_sanitize') == 'none'
  nginx = find_program('nginx', '/usr/sbin/nginx', required : false)
  if nginx.found()
    test('deploy', python3,
      args : [files('deploy/test_deploy.py'), meson.project_build_root(), characters_dir],
      depends : [sketchfaced], timeout : 120, is_parallel : false)
  endif
  # 50 rounds of kill -9 (the script's default).
  test('crash', python3,
    args : [files('deploy/test_crash.py'), meson.project_build_root(), characters_dir],
    depends : [sketchfaced], timeout : 300, is_parallel : false)
  test('hostile', python3,
    args : [files('deploy/test_hostile.py'), meson.project_build_root(), characters_dir],
    depends : [sketchfaced, sketchface_load], timeout : 180, is_parallel : false)
  test('soak', python3,
    args : [files('deploy/test_soak.py'), meson.project_build_root(), characters_dir],
    depends : [sketchfaced, sketchface_load], timeout : 180, is_parallel : false)
endif

# PIE, RELRO/BIND_NOW, stack protector and (optimised, unsanitised) FORTIFY.
hardening_fortify = get_option('optimization') not in ['0', 'g'] and get_option('b_sanitize') == 'none'
test('hardening', find_program('bash'),
  args : [files('hardening_test.sh'), hardening_fortify ? 'yes' : 'no', sketchfaced, sketchface_cli,
          sketchface_train, sketchface_client_cli],
  timeout : 60)

subdir('fuzz')
