# libFuzzer harnesses (scripts/fuzz builds and runs them), one per input the
# program takes from outside: protocol messages, phoneme symbols, phoneme
# files, the model and the daemon's settings.  The whole build is
# instrumented for coverage (the top-level meson.build adds
# -fsanitize=fuzzer-no-link); only these executables link libFuzzer itself.
fuzz_link = ['-fsanitize=fuzzer']
fuzz_check = files('fuzz_check.c')

fuzz_targets = {
  'phoneme': {'sources': files('fuzz_phoneme.c'), 'deps': [core_dep], 'objects': []},
  'model': {'sources': files('fuzz_model.c'), 'deps': [core_dep, m_dep], 'objects': []},
  'phoneme-file': {'sources': files('fuzz_phoneme_file.c'), 'deps': [cjson_dep],
    'objects': [visemed.extract_objects(phoneme_file_c)],
    'inc': cli_inc},
  'session': {'sources': files('fuzz_session.c'), 'deps': [session_dep], 'objects': []},
}
if lws_dep.found()
  fuzz_targets += {'config': {'sources': files('fuzz_config.c'), 'deps': [daemon_dep],
    'objects': []}}
endif

fuzzers = []
foreach name, t : fuzz_targets
  fuzzers += executable('fuzz-' + name, t['sources'], fuzz_check,
    include_directories: [public_inc, t.get('inc', public_inc)],
    dependencies: t['deps'] + [cjson_dep],
    objects: t['objects'],
    c_args: fuzz_link,
    link_args: fuzz_link)
endforeach
