# The service unit (docs/OPERATIONS.md): configured with the install paths
# and installed with the binary, when the daemon is built.
if lws_dep.found()
  prefix = get_option('prefix')
  unit_conf = configuration_data()
  unit_conf.set('bindir', prefix / get_option('bindir'))
  unit_conf.set('sysconfdir', prefix / get_option('sysconfdir'))
  # Without libsystemd the daemon sends neither READY=1 nor WATCHDOG=1.
  unit_conf.set('service_type', systemd_dep.found() ? 'notify' : 'exec')
  unit_conf.set('watchdog_sec', systemd_dep.found() ? '10s' : '0')

  # systemd.pc's unit directory rebased onto our prefix, where systemd
  # looks too: /usr/local/lib/systemd/system for the default prefix,
  # /usr/lib/systemd/system for --prefix=/usr.
  unit_dir = prefix / 'lib' / 'systemd' / 'system'
  systemd_pc = dependency('systemd', required: false)
  if systemd_pc.found()
    pc_dir = systemd_pc.get_variable(pkgconfig: 'systemdsystemunitdir',
      pkgconfig_define: ['root_prefix', prefix], default_value: '')
    if pc_dir.startswith(prefix + '/')
      unit_dir = pc_dir
    endif
  endif

  configure_file(input: 'visemed.service.in', output: 'visemed.service',
    configuration: unit_conf, install: true, install_dir: unit_dir)
endif
