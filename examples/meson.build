# The example, built on its own against an installed libvisemed, found the
# way a game engine's build would find it: by pkg-config.
#
#   meson setup build-example examples && meson compile -C build-example
#
# -Ddefault_library=static links libvisemed.a instead of libvisemed.so.  Only
# visemed's own dependency follows it: Debian ships no static cJSON or
# libsndfile, so those stay shared either way.
project('visemed-example', 'c', default_options: ['warning_level=3'])

visemed_dep = dependency('visemed', static: get_option('default_library') == 'static')
m_dep = meson.get_compiler('c').find_library('m', required: false) # ceil()

executable('render_frames', 'render_frames.c',
  dependencies: [visemed_dep, dependency('sndfile'), dependency('libcjson'), m_dep])
