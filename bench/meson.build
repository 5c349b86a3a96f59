# Benchmarks: built, never installed, not tests.  See docs/BENCHMARKS.md.

bench_build = 'buildtype @0@, -O@1@, @2@ @3@'.format(get_option('buildtype'),
  get_option('optimization'), cc.get_id(), cc.version())

# bench-analyser: seconds of audio analysed per CPU second, ours against
# aubio's yinfft pitch, at 16 and 48 kHz.  Skipped without libaubio.
aubio_dep = dependency('aubio', required: false)
if aubio_dep.found()
  executable('bench-analyser', files('bench_analyser.c'),
    c_args: ['-DBENCH_BUILD="@0@"'.format(bench_build),
             '-DBENCH_AUBIO_VERSION="@0@"'.format(aubio_dep.version())],
    dependencies: [core_dep, sndfile_dep, aubio_dep, m_dep],
    install: false,
    build_by_default: true)
else
  message('aubio not found: bench-analyser will not be built')
endif

# bench-sessions: N analysers at once, as N daemon sessions run them (x real
# time per analyser with the caches shared, creation cost).
executable('bench-sessions', files('bench_sessions.c'),
  dependencies: [core_dep, sndfile_dep, m_dep],
  install: false,
  build_by_default: true)

# bench-wakeup: how late an idle process wakes for a 240 Hz timerfd on this
# machine (the floor under the daemon's jitter with few sessions).
executable('bench-wakeup', files('bench_wakeup.c'),
  install: false,
  build_by_default: true)

# bench-render: the offline pipeline of `visemed render` per 60 s clip (in
# process and as the program), and vm_scheduler_frame / frame encoding per
# frame with 10 visemes active.
executable('bench-render', files('bench_render.c'),
  c_args: ['-DBENCH_BUILD="@0@"'.format(bench_build),
           '-DBENCH_VISEMED="@0@"'.format(visemed.full_path())],
  dependencies: [core_dep, sndfile_dep, cjson_dep, m_dep],
  install: false,
  build_by_default: true)

# loadgen: the daemon benchmark (issue 4): N WebSocket sessions against
# `visemed serve`, each producer and consumer, frame timing at the client,
# daemon CPU / memory / metrics; bench/run_load.sh drives it.
# libmalloc_count.so: an LD_PRELOAD allocation counter for the daemon.
if lws_dep.found()
  loadgen_deps = [lws_dep, threads_dep, m_dep]
  loadgen_args = []
  if libev_dep.found()
    loadgen_deps += libev_dep
    loadgen_args += '-DVM_HAVE_LIBEV=1'
  endif
  executable('loadgen', files('loadgen.c'),
    dependencies: loadgen_deps,
    c_args: loadgen_args,
    install: false,
    build_by_default: true)
endif
shared_library('malloc_count', files('malloc_count.c'),
  install: false,
  build_by_default: true)

# bench-recognise: the phone recogniser (issue 10): x real time, finality
# delay, phonemes unchanged by waiting longer, frame-class agreement with
# espeak-ng's phonemes; -l N for cost over a long stream.
if pocketsphinx_dep.found()
  executable('bench-recognise', files('bench_recognise.c'),
    dependencies: [core_dep, sndfile_dep, cjson_dep, m_dep],
    install: false,
    build_by_default: true)
endif
