project('visemed', 'c',
  version: '0.1.0',
  license: 'MIT',
  meson_version: '>= 0.63',
  default_options: ['c_std=c11', 'warning_level=3', 'buildtype=debugoptimized'])

cc = meson.get_compiler('c')
add_project_arguments('-D_GNU_SOURCE', language: 'c')
add_project_arguments(cc.get_supported_arguments(
  '-Wshadow', '-Wstrict-prototypes', '-Wmissing-prototypes', '-Wno-unused-parameter',
  '-Wformat=2', '-Wvla', '-Wimplicit-fallthrough'), language: 'c')

m_dep = cc.find_library('m')
# The real FFT under the pitch stage (src/core/fft.h), one back end per build:
# FFTW (GPL-2+) by default, or KissFFT (BSD-3-Clause) for a library that
# stays under permissive licences (README.md, "Dependencies and why").
fft_backend = {
  'fftw': {'dep': 'fftw3f', 'source': 'fft_fftw.c'},
  'kissfft': {'dep': 'kissfft-float', 'source': 'fft_kiss.c'},
}[get_option('fft')]
fft_dep = dependency(fft_backend['dep'])
cjson_dep = dependency('libcjson')
sndfile_dep = dependency('sndfile')
threads_dep = dependency('threads')
espeak_dep = dependency('espeak-ng', required: get_option('espeak'))
lws_dep = dependency('libwebsockets', required: get_option('daemon'))
portaudio_dep = dependency('portaudio-2.0', required: get_option('portaudio'))
systemd_dep = dependency('libsystemd', required: get_option('systemd'))
libev_dep = cc.find_library('ev', has_headers: ['ev.h'], required: get_option('libev'))
uring_dep = dependency('liburing', required: get_option('io_uring'))
liblo_dep = dependency('liblo', required: get_option('vmc'))
# The phone recogniser (include/visemed/recognise.h): PocketSphinx's allphone
# search; without it recognise_none.c, whose constructor says what to install.
# libsoxr resamples whole files for the forced aligner and the audio files
# the program reads outside 8-48 kHz (src/cli/wav.c); the recogniser
# resamples on its own, with less latency (recognise_pocketsphinx.c says why).
pocketsphinx_dep = dependency('pocketsphinx', required: get_option('recognise'))
soxr_dep = dependency('soxr', required: get_option('recognise').enabled())
python = find_program('/usr/bin/python3', 'python3')

# -Dfuzz=true: every object instrumented for libFuzzer's coverage, and the
# float-to-integer overflows that UBSan leaves out by default caught too;
# tests/fuzz links the harnesses (scripts/fuzz sets this build up).
if get_option('fuzz')
  if cc.get_id() != 'clang'
    error('-Dfuzz=true needs clang: CC=clang meson setup ... (scripts/fuzz does it)')
  endif
  if not get_option('b_sanitize').contains('address')
    error('-Dfuzz=true needs -Db_sanitize=address,undefined -Db_lundef=false (scripts/fuzz)')
  endif
  add_project_arguments('-fsanitize=fuzzer-no-link', '-fsanitize=float-cast-overflow',
    '-fno-sanitize-recover=all', language: 'c')
  add_project_link_arguments('-fsanitize=float-cast-overflow', language: 'c')
endif

# each layer sets its own include path (src/meson.build)

subdir('src')
subdir('systemd')
subdir('tests')
if get_option('fuzz')
  subdir('tests/fuzz')
endif
subdir('bench')

install_data('config/visemed.json', 'config/model.json',
  install_dir: get_option('sysconfdir') / 'visemed')
