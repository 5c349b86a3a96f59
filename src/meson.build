# The core: every stage of the pipeline, no transport and no audio device.
# The program and the tests link this same static library.
default_model_c = custom_target('default-model',
  input: files('../config/model.json'),
  output: 'default_model.c',
  command: [python, files('../scripts/embed.py'), 'vm_default_model_json', '@INPUT@', '@OUTPUT@'])

core_sources = files(
  'analyser.c',   # audio -> pitch/intensity track (facade)
  'pitch.c',      #   Boersma autocorrelation + fixed-lag path finder
  'intensity.c',  #   Praat-style intensity
  'shared.c',     #   tables shared per (rate, pitch floor)
  'phoneme.c',    # symbols in five alphabets -> phone inventory
  'viseme.c',     # phone -> viseme under a model
  'config.c',     # the model (and daemon settings) from JSON
  'weights.c',    # expressive weights, Eq. 1-2
  'coart.c',      # co-articulation envelopes and frame combination
  'scheduler.c',  # incremental scheduler with lookahead
  'output.c',     # frames as protocol JSON / CSV
)
core_deps = [m_dep, fftw_dep, cjson_dep, threads_dep] # threads: the shared-table mutex

libcore = static_library('visemed-core', core_sources, default_model_c,
  include_directories: inc,
  dependencies: core_deps)
core_dep = declare_dependency(link_with: libcore, include_directories: inc,
  dependencies: core_deps)

# Command-line front ends (files, TTS), shared by the program and the tests.
cli_sources = files('cli.c', 'wavio.c', 'source.c', 'render.c')
cli_deps = [core_dep, sndfile_dep, cjson_dep]
program_sources = files('main.c', 'cmd_analyse.c', 'cmd_render.c')
if espeak_dep.found()
  cli_sources += files('tts.c')
  cli_deps += espeak_dep
  program_sources += files('cmd_say.c')
endif
libcli = static_library('visemed-cli', cli_sources,
  include_directories: inc,
  dependencies: cli_deps)
cli_dep = declare_dependency(link_with: libcli, dependencies: cli_deps)

program_args = []
program_deps = [cli_dep]
if espeak_dep.found()
  program_args += '-DVM_HAVE_ESPEAK=1'
endif

# Sessions and the protocol: the daemon's logic, without transport, so that
# tests drive it directly.
libsession = static_library('visemed-session',
  files('session.c', 'protocol.c', 'metrics.c'),
  include_directories: inc, dependencies: [core_dep, cjson_dep])
session_dep = declare_dependency(link_with: libsession, dependencies: [core_dep, cjson_dep])

# The daemon: the only code that includes libwebsockets.h and portaudio.h.
if lws_dep.found()
  daemon_sources = files('server.c', 'sendq.c', 'sockstat.c', 'notify.c', 'cmd_serve.c')
  daemon_args = ['-DVM_HAVE_DAEMON=1']
  daemon_deps = [session_dep, lws_dep]
  if portaudio_dep.found()
    daemon_sources += files('capture.c')
    daemon_args += '-DVM_HAVE_PORTAUDIO=1'
    daemon_deps += portaudio_dep
  endif
  # libev (epoll) under libwebsockets when its event-lib plugin is there
  if libev_dep.found()
    daemon_args += '-DVM_HAVE_LIBEV=1'
    daemon_deps += libev_dep
  endif
  # the tick's frames in one system call per batch
  if uring_dep.found()
    daemon_args += '-DVM_HAVE_URING=1'
    daemon_deps += uring_dep
  endif
  if systemd_dep.found()
    daemon_args += '-DVM_HAVE_SYSTEMD=1'
    daemon_deps += systemd_dep
  endif
  libdaemon = static_library('visemed-daemon', daemon_sources,
    include_directories: inc, dependencies: daemon_deps, c_args: daemon_args)
  program_deps += declare_dependency(link_with: libdaemon, dependencies: daemon_deps)
  program_args += daemon_args
endif

visemed = executable('visemed', program_sources,
  dependencies: program_deps,
  c_args: program_args,
  install: true)
