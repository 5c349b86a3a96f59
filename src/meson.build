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

# The man page, from the program's own --help and --version (help2man is
# optional: without it there is no page), with each command's --help.
help2man = find_program('help2man', required: false)
if help2man.found()
  man_commands = custom_target('man-commands',
    output: 'visemed-commands.h2m',
    command: [files('../scripts/man-sections'), visemed, '@OUTPUT@'])
  custom_target('man',
    input: [files('../docs/visemed.h2m'), man_commands],
    output: 'visemed.1',
    command: [help2man, '--no-info', '--output=@OUTPUT@', '--include=@INPUT0@',
      '--include=@INPUT1@',
      '--name=real-time speech animation: viseme weights from speech and phonemes', visemed],
    install: true,
    install_dir: get_option('mandir') / 'man1')
endif
