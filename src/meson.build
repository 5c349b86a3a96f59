# The core: every stage of the pipeline, no transport and no audio device.
# The program and the tests link this same static library.
core_sources = files(
  'analyser.c',
  'intensity.c',
  'pitch.c',
)
core_deps = [m_dep, fftw_dep]

libcore = static_library('visemed-core', core_sources,
  include_directories: inc,
  dependencies: core_deps)
core_dep = declare_dependency(link_with: libcore, include_directories: inc,
  dependencies: core_deps)

# Command-line front ends (file I/O), shared by the program and the tests.
libcli = static_library('visemed-cli', files('cli.c', 'wavio.c'),
  include_directories: inc,
  dependencies: [core_dep, sndfile_dep])
cli_dep = declare_dependency(link_with: libcli, dependencies: [core_dep, sndfile_dep])

visemed = executable('visemed',
  files('main.c', 'cmd_analyse.c'),
  dependencies: [cli_dep],
  install: true)
