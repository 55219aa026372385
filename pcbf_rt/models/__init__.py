"""Library-defined problems that configs, the CLI and the tests refer to by name."""
