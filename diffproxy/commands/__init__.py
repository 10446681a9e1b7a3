"""Sub-commands of the `diffproxy` command line, one module each (see `diffproxy.cli`)."""
