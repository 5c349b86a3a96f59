cmocka_dep = dependency('cmocka')
wrap_args = ['-Wl,--wrap=malloc', '-Wl,--wrap=calloc', '-Wl,--wrap=realloc',
             '-Wl,--wrap=fftwf_malloc', '-Wl,--wrap=pthread_mutex_lock']
alloc_count = static_library('alloc-count', 'alloc_count.c', dependencies: threads_dep)
tap_env = ['CMOCKA_MESSAGE_OUTPUT=TAP']

test('analyser',
  executable('test-analyser', 'test_analyser.c',
    dependencies: [core_dep, cmocka_dep, threads_dep],
    link_with: alloc_count, link_args: wrap_args),
  protocol: 'tap', env: tap_env, timeout: 120)

# Integration tests in Python: Debian's interpreter, where python3-websockets
# lives, whatever python3 comes first on PATH.
cli_env = ['VISEMED=' + visemed.full_path(), 'PYTHONDONTWRITEBYTECODE=1']

test('cli-analyse', python, args: [files('test_cli_analyse.py')],
  env: cli_env, protocol: 'tap', depends: visemed, timeout: 120)

test('phoneme',
  executable('test-phoneme', 'test_phoneme.c', dependencies: [core_dep, cmocka_dep]),
  protocol: 'tap', env: tap_env)

test('model',
  executable('test-model', 'test_model.c',
    dependencies: [core_dep, cmocka_dep, threads_dep],
    link_with: alloc_count, link_args: wrap_args),
  protocol: 'tap', env: tap_env, timeout: 120)

test('cli-render', python, args: [files('test_cli_render.py')],
  env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)

test('session',
  executable('test-session', 'test_session.c',
    dependencies: [session_dep, cmocka_dep, threads_dep],
    link_with: alloc_count, link_args: wrap_args),
  protocol: 'tap', env: tap_env, timeout: 120)

test('serve', python, args: [files('test_serve.py')],
  env: cli_env, protocol: 'tap', depends: visemed, timeout: 400)

test('capture', python, args: [files('test_capture.py')],
  env: cli_env, protocol: 'tap', depends: visemed, timeout: 240)
