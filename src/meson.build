# One folder per layer; each gets only its own and the lower layers' headers,
# so the compiler enforces the layering:
#   util     JSON files with comments (used by core and daemon)
#   core     the pipeline of the paper: libvisemed, installed (include/visemed/)
#   session  the session protocol, without transport
#   daemon   transport, tick, back ends, capture, notify (libwebsockets, PortAudio)
#   cli      the visemed program
public_inc = include_directories('../include')

subdir('util')
subdir('core')
subdir('session')
subdir('daemon')
subdir('cli')

visemed = executable('visemed', cli_sources,
  include_directories: [public_inc, cli_inc],
  dependencies: cli_deps,
  c_args: cli_args + '-DVM_VERSION="@0@"'.format(meson.project_version()), # --version
  install: true)
