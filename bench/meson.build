# Benchmarks: built, never installed, not tests.  See docs/BENCHMARKS.md.

# bench-analyser: seconds of audio analysed per CPU second, ours against
# aubio's yinfft pitch, at 16 and 48 kHz.  Skipped without libaubio.
aubio_dep = dependency('aubio', required: false)
if aubio_dep.found()
  executable('bench-analyser', files('bench_analyser.c'),
    dependencies: [core_dep, sndfile_dep, aubio_dep, m_dep],
    install: false,
    build_by_default: true)
else
  message('aubio not found: bench-analyser will not be built')
endif
