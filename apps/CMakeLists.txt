# Thin executables: parse arguments, load config, call the library.
