# The core: every stage of the pipeline, no transport, no audio device, no
# sockets.  Built as libvisemed, shared and static: the program and the tests
# link the static one, `meson install` installs both with the headers of
# include/visemed/ and visemed.pc.
default_model_c = custom_target('default-model',
  input: files('../../config/model.json'),
  output: 'default_model.c',
  command: [python, files('../../scripts/embed.py'), 'vm_default_model_json', '@INPUT@', '@OUTPUT@'])

# The spectral recogniser's weights (scripts/train-spectral.py makes them).
spectral_json_c = custom_target('spectral-weights',
  input: files('../../config/spectral.json'),
  output: 'spectral_json.c',
  command: [python, files('../../scripts/embed.py'), 'vm_spectral_json', '@INPUT@', '@OUTPUT@'])

# The shipped output sets (config/outputs/NAME.json), compiled in so that a
# name works without installation; installed too, as examples to copy.
output_sets = ['visemes', 'oculus', 'arkit', 'vrm', 'vrm0', 'live2d', 'rhubarb']
output_sets_c = []
foreach o : output_sets
  output_sets_c += custom_target('output-' + o,
    input: files('../../config/outputs/' + o + '.json'),
    output: 'output_' + o + '.c',
    command: [python, files('../../scripts/embed.py'), 'vm_output_' + o + '_json', '@INPUT@', '@OUTPUT@'])
  install_data('../../config/outputs/' + o + '.json', install_dir: get_option('sysconfdir') / 'visemed' / 'outputs')
endforeach

core_sources = files(
  'analyser.c',    # audio -> pitch/intensity track (facade)
  'pitch.c',       #   Boersma autocorrelation + fixed-lag path finder
  fft_backend['source'], # its real FFT: fft_fftw.c or fft_kiss.c (option fft)
  'intensity.c',   #   Praat-style intensity
  'table_cache.c', #   tables shared per (rate, pitch floor)
  'phoneme.c',     # symbols in five alphabets -> phone inventory
  'model.c',       # the model's queries: phone -> viseme
  'model_json.c',  # the model from JSON
  'weights.c',     # expressive weights, Eq. 1-2
  'coart.c',       # co-articulation envelopes and frame combination
  'scheduler.c',   # incremental scheduler with lookahead
  'encode.c',      # frames and messages as protocol JSON / CSV
  'retarget.c',    # output sets: visemes -> a rig's names (ARKit, VRM ...)
  'pipeline.c',    # analyser + scheduler + encoder, as render and sessions run them
  'version.c',
  'recognise.c',   # the recogniser: its settings and back ends
  'recognise_spectral.c', # its default back end: MFCC frames, a small network
  'g2p.c',         # words -> phonemes by espeak-ng (when built in)
  'timing.c',      # TTS and aligner timings (Polly, Azure, words) -> phonemes
)
core_deps = [m_dep, fft_dep, cjson_dep, threads_dep] # threads: the table cache's mutex
# espeak-ng's text-to-phoneme (g2p.c) for word timings and the aligner's
# words out of its dictionary; without it g2p.c says so.
if espeak_dep.found()
  core_deps += declare_dependency(dependencies: espeak_dep, compile_args: '-DVM_HAVE_ESPEAK=1')
endif
# The allphone recogniser: PocketSphinx when it is there (option recognise),
# else the back end that says what to install.
if pocketsphinx_dep.found()
  core_sources += files('recognise_pocketsphinx.c')
  core_deps += pocketsphinx_dep
else
  core_sources += files('recognise_none.c')
endif
# The forced aligner (include/visemed/align.h): PocketSphinx's grammar search
# and libsoxr for 8-48 kHz, espeak-ng (when built in) for the words the
# dictionary lacks; else align_none.c, whose constructor says what to install.
if pocketsphinx_dep.found() and soxr_dep.found()
  core_sources += files('align_pocketsphinx.c')
  core_deps += soxr_dep
  if espeak_dep.found()
    core_deps += declare_dependency(compile_args: '-DVM_ALIGN_ESPEAK=1')
  endif
else
  core_sources += files('align_none.c')
endif

# Speech from text, streamed from a worker thread (include/visemed/speech.h):
# the daemon's `speak`, with espeak-ng.
if espeak_dep.found()
  core_sources += files('speech.c')
  core_deps += declare_dependency(dependencies: espeak_dep,
    compile_args: '-DVM_HAVE_SPEECH=1')
endif

libvisemed = both_libraries('visemed', core_sources, util_sources, default_model_c,
  spectral_json_c, output_sets_c,
  include_directories: [public_inc, util_inc],
  dependencies: core_deps,
  c_args: '-DVM_VERSION="@0@"'.format(meson.project_version()),
  version: meson.project_version(),
  soversion: '0',
  install: true)
core_dep = declare_dependency(link_with: libvisemed.get_static_lib(),
  include_directories: public_inc,
  dependencies: core_deps)

install_headers(
  '../../include/visemed/visemed.h',
  '../../include/visemed/align.h',
  '../../include/visemed/analyser.h',
  '../../include/visemed/coart.h',
  '../../include/visemed/encode.h',
  '../../include/visemed/model.h',
  '../../include/visemed/phoneme.h',
  '../../include/visemed/pipeline.h',
  '../../include/visemed/recognise.h',
  '../../include/visemed/retarget.h',
  '../../include/visemed/scheduler.h',
  '../../include/visemed/timing.h',
  '../../include/visemed/weights.h',
  subdir: 'visemed')
if espeak_dep.found() # speech.c is built with espeak-ng only
  install_headers('../../include/visemed/speech.h', subdir: 'visemed')
endif

pkg = import('pkgconfig')
pkg.generate(libvisemed,
  name: 'visemed',
  filebase: 'visemed',
  description: 'Expressive speech animation: audio and phonemes to viseme weights')
