# Sessions and the protocol: the daemon's logic without transport (no
# libwebsockets), so that tests drive it directly.
session_inc = include_directories('.')
libsession = static_library('visemed-session',
  files('session.c', 'protocol.c', 'metrics.c'),
  include_directories: [public_inc, session_inc],
  dependencies: [core_dep, cjson_dep])
session_dep = declare_dependency(link_with: libsession,
  include_directories: session_inc,
  dependencies: [core_dep, cjson_dep])
