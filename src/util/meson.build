# Built into libvisemed (core), whose objects the daemon links too.
util_inc = include_directories('.')
util_sources = files('jsonc.c')
