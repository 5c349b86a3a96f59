# The daemon: the only code that includes libwebsockets.h and portaudio.h.
daemon_inc = include_directories('.')
daemon_args = []
if lws_dep.found()
  daemon_sources = files('server.c', 'server_config.c', 'sendq.c', 'sockstat.c', 'notify.c')
  daemon_args += '-DVM_HAVE_DAEMON=1'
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
    include_directories: [public_inc, util_inc, daemon_inc],
    dependencies: daemon_deps, c_args: daemon_args)
  daemon_dep = declare_dependency(link_with: libdaemon, include_directories: daemon_inc,
    dependencies: daemon_deps, compile_args: daemon_args)
endif
