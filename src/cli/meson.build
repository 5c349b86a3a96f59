# The visemed program: subcommands, and the front ends they share (WAV
# files, phoneme files, TTS, the offline renderer).
phoneme_file_c = files('phoneme_file.c') # also in tests/fuzz, as the program's object
cli_sources = files('main.c', 'cli.c', 'wav.c', 'render.c',
  'cmd_analyse.c', 'cmd_render.c', 'cmd_align.c') + phoneme_file_c
cli_deps = [core_dep, sndfile_dep, cjson_dep]
cli_args = []
# libsoxr resamples files outside the pipeline's 8-48 kHz (wav.c)
if soxr_dep.found()
  cli_deps += soxr_dep
  cli_args += '-DVM_HAVE_SOXR=1'
endif
if espeak_dep.found()
  cli_sources += files('tts.c', 'cmd_say.c')
  cli_deps += espeak_dep
  cli_args += '-DVM_HAVE_ESPEAK=1'
endif
if lws_dep.found()
  cli_sources += files('cmd_serve.c')
  cli_deps += daemon_dep
endif

cli_inc = include_directories('.')
# the executable itself is defined in src/meson.build, so that it is build/src/visemed
