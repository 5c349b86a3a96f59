cmocka_dep = dependency('cmocka')
dl_dep = dependency('dl')
tap_env = ['CMOCKA_MESSAGE_OUTPUT=TAP']

# The counter of the real-time tests (alloc_count.h) is preloaded, not linked:
# only a library ahead of libc in the search order sees libc's own
# allocations (alloc_preload.c says why, and what it does under ASan).
alloc_preload = shared_library('alloc-preload', 'alloc_preload.c',
  dependencies: [threads_dep, dl_dep], install: false)
alloc_count = static_library('alloc-count', 'alloc_count.c', dependencies: [cmocka_dep, dl_dep])
rt_env = environment({'CMOCKA_MESSAGE_OUTPUT': 'TAP', 'LD_PRELOAD': alloc_preload.full_path()})
if get_option('b_sanitize').contains('address')
  # ASan refuses to start unless its runtime is the first library; the
  # counter, which defines no allocator there, goes ahead of it.
  rt_env.append('ASAN_OPTIONS', 'verify_asan_link_order=0', separator: ':')
endif

# FFTW's allocator is counted by name (the fftw back end's); the self-test
# checks that when FFTW is there, whichever back end this build uses.
fftw_test_dep = dependency('fftw3f', required: false)
test('alloc-count',
  executable('test-alloc-count', 'test_alloc_count.c',
    dependencies: [cmocka_dep, threads_dep, fftw_test_dep], link_with: alloc_count,
    c_args: fftw_test_dep.found() ? ['-DVM_TEST_FFTW=1'] : []),
  protocol: 'tap', env: rt_env, depends: alloc_preload)

test('analyser',
  executable('test-analyser', 'test_analyser.c',
    dependencies: [core_dep, cmocka_dep, threads_dep], link_with: alloc_count),
  protocol: 'tap', env: rt_env, depends: alloc_preload, timeout: 120)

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
    dependencies: [core_dep, cmocka_dep, threads_dep], link_with: alloc_count),
  protocol: 'tap', env: rt_env, depends: alloc_preload, timeout: 120)

test('pipeline',
  executable('test-pipeline', 'test_pipeline.c',
    dependencies: [core_dep, cmocka_dep, cjson_dep], link_with: alloc_count,
    c_args: '-DVM_TEST_VERSION="@0@"'.format(meson.project_version())),
  protocol: 'tap', env: rt_env, depends: alloc_preload)

test('cli-render', python, args: [files('test_cli_render.py')],
  env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)

# Audio files of every format libsndfile reads, made with sox, lame, opusenc.
test('audio-files', python, args: [files('test_audio_files.py')],
  env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)

test('session',
  executable('test-session', 'test_session.c',
    dependencies: [session_dep, cmocka_dep, threads_dep], link_with: alloc_count),
  protocol: 'tap', env: rt_env, depends: alloc_preload, timeout: 120)

# The daemon's tests, in the builds that have it; capture also needs
# PortAudio, and `visemed say` for its speech.
if lws_dep.found()
  test('serve', python, args: [files('test_serve.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 400)
  # Many sessions over one connection (/v1/mux), JSON and binary frames.
  test('mux', python, args: [files('test_mux.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # Attacks on /v1/mux: tokens, ownership, floods; its control queues, speak.
  test('mux-attacks', python, args: [files('test_mux_attacks.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 400)
  # Timings of TTS engines and aligners over WebSocket (format in phonemes).
  test('formats', python, args: [files('test_formats.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # Output sets: every set on speech, and per consumer through a socket.
  test('outputs', python, args: [files('test_outputs.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # G.711 audio and speech from text (speak) through a socket.
  test('speak', python, args: [files('test_speak.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # The attacks of the adversarial run, one regression test each.
  test('attacks', python, args: [files('test_attacks.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  if liblo_dep.found()
    test('sink-vmc',
      executable('test-sink-vmc', 'test_sink_vmc.c',
        dependencies: [daemon_dep, core_dep, cmocka_dep], link_with: alloc_count),
      protocol: 'tap', env: rt_env, depends: alloc_preload)
  endif
  # Sinks: VMC received by liblo's oscdump, VTube Studio against a test
  # server of its published API.
  test('sinks', python, args: [files('test_sinks.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # The JavaScript client (clients/js) with node's own test runner, and the
  # preview page in headless Chromium over the DevTools protocol; each is
  # skipped where its program is missing.
  node = find_program('node', 'nodejs', required: false)
  if node.found()
    test('js-client', node, args: ['--test', '--test-reporter=tap', files('js/client.test.mjs')],
      env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  else
    test('js-client', python, args: [files('skip.py'), 'node (Debian nodejs) is not installed'],
      protocol: 'tap')
  endif
  test('py-client', python, args: [files('test_py_client.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 120)
  test('preview', python, args: [files('test_preview.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # Graceful drain (SIGQUIT, POST /drain), /readyz, the instance name.
  test('drain', python, args: [files('test_drain.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # Many daemons behind HAProxy (examples/scale-out); skipped without it.
  test('scale', python, args: [files('test_scale.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
  # Tokens, Origins and TLS (certificates made with the openssl command).
  test('security', python, args: [files('test_security.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 300)
endif

if lws_dep.found() and portaudio_dep.found() and espeak_dep.found()
  test('capture', python, args: [files('test_capture.py')],
    env: cli_env, protocol: 'tap', depends: visemed, timeout: 240)
endif

# The forced aligner: speech from libespeak-ng when the build has it; the
# build's back end decides what the test expects.
align_test_args = []
align_test_deps = [core_dep, cmocka_dep]
if pocketsphinx_dep.found() and soxr_dep.found()
  align_test_args += '-DVM_TEST_ALIGN=1'
  align_test_deps += soxr_dep
endif
if espeak_dep.found()
  align_test_args += '-DVM_TEST_ESPEAK=1'
  align_test_deps += espeak_dep
endif
test('align',
  executable('test-align', 'test_align.c', dependencies: align_test_deps,
    c_args: align_test_args),
  protocol: 'tap', env: tap_env, timeout: 300)

# The phone recogniser on espeak-ng's speech, made by `visemed say`, once per
# back end; allphone without PocketSphinx: the -ENOSYS of recognise_none.c.
test_recognise = executable('test-recognise', 'test_recognise.c',
  dependencies: [core_dep, cmocka_dep, sndfile_dep, cjson_dep, m_dep],
  c_args: pocketsphinx_dep.found() ? [] : ['-DVM_TEST_NO_ALLPHONE=1'])
# Without espeak-ng there is no speech: the spectral back end is then left
# to the tests of render and the daemon; allphone's -ENOSYS still runs.
foreach method : espeak_dep.found() ? ['spectral', 'allphone'] : ['allphone']
  test('recognise-' + method, test_recognise,
    protocol: 'tap', env: tap_env + ['VISEMED=' + visemed.full_path(),
      'VM_TEST_RECOGNISE_METHOD=' + method], depends: visemed, timeout: 600)
endforeach
