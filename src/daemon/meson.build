# The daemon: the only code that includes libwebsockets.h and portaudio.h.
# Back ends are files behind small interfaces; this is where a build picks
# them (the event loop and the frame writes also have a run-time setting,
# `backends` in config/visemed.json):
#   loop.h     loop_libev.c (with libev) and loop_poll.c
#   clock.h    clock_timerfd.c (Linux) or clock_lws.c (POSIX)
#   signals.h  signals_fd.c (Linux) or signals_pipe.c (POSIX)
#   sendq.h    sendq_uring.c (liburing) or sendq_none.c
#   sockstat.h sockstat_linux.c or sockstat_none.c
#   capture.h  capture.c (PortAudio) or capture_none.c
#   sink.h     sink_vmc.c (liblo) or sink_vmc_none.c; sink_vtubestudio.c
#   notify.c   sd_notify with libsystemd, else nothing
#   auth.c     tokens, roles and Origins; tls.c checks certificates with
#              OpenSSL, which libwebsockets' TLS is built on (LWS_WITH_TLS)
# -Dportable=true keeps to POSIX and libwebsockets (no timerfd, signalfd,
# io_uring, SIOCOUTQNSD, prctl), as macOS and the BSDs have.
daemon_inc = include_directories('.')
# The preview page (web/) and the JavaScript client it uses, compiled in
# like the model (scripts/embed.py) and served at GET / (web.c).
web_files = {
  'index_html': '../../web/index.html',
  'preview_css': '../../web/preview.css',
  'preview_js': '../../web/preview.js',
  'face_js': '../../web/face.js',
  'plot_js': '../../web/plot.js',
  'audio_js': '../../web/audio.js',
  'mic_worklet_js': '../../web/mic-worklet.js',
  'visemed_js': '../../clients/js/visemed.js',
}
web_c = []
foreach name, src : web_files
  web_c += custom_target('web-' + name,
    input: files(src),
    output: 'web_' + name + '.c',
    command: [python, files('../../scripts/embed.py'), 'vm_web_' + name, '@INPUT@', '@OUTPUT@'])
endforeach
if lws_dep.found()
  linux = host_machine.system() == 'linux' and not get_option('portable')
  daemon_sources = files('server.c', 'mux.c', 'server_config.c', 'auth.c', 'tls.c', 'watch.c', 'loop.c',
    'loop_poll.c', 'notify.c', 'sink.c', 'sink_vtubestudio.c', 'web.c') + web_c
  daemon_args = ['-DVM_HAVE_DAEMON=1']
  daemon_deps = [session_dep, lws_dep, dependency('openssl'), cjson_dep]
  if linux
    daemon_sources += files('clock_timerfd.c', 'signals_fd.c', 'sockstat_linux.c')
    daemon_args += '-DVM_LINUX_INTERFACES=1'
  else
    daemon_sources += files('clock_lws.c', 'signals_pipe.c', 'sockstat_none.c')
  endif
  if portaudio_dep.found()
    daemon_sources += files('capture.c')
    daemon_deps += portaudio_dep
  else
    daemon_sources += files('capture_none.c')
  endif
  if libev_dep.found()
    daemon_sources += files('loop_libev.c')
    daemon_args += '-DVM_HAVE_LIBEV=1'
    daemon_deps += libev_dep
  endif
  if uring_dep.found() and linux
    daemon_sources += files('sendq_uring.c')
    daemon_deps += uring_dep
  else
    daemon_sources += files('sendq_none.c')
  endif
  if liblo_dep.found()
    daemon_sources += files('sink_vmc.c')
    daemon_deps += liblo_dep
  else
    daemon_sources += files('sink_vmc_none.c')
  endif
  if systemd_dep.found()
    daemon_args += '-DVM_HAVE_SYSTEMD=1'
    daemon_deps += systemd_dep
  endif
  libdaemon = static_library('visemed-daemon', daemon_sources,
    include_directories: [public_inc, util_inc, daemon_inc],
    dependencies: daemon_deps, c_args: daemon_args)
  daemon_dep = declare_dependency(link_with: libdaemon, include_directories: daemon_inc,
    dependencies: daemon_deps, compile_args: ['-DVM_HAVE_DAEMON=1'])
endif
