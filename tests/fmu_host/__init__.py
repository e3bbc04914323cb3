"""Test hosts for the FMUs: a C master (host.c) and the Python helpers the FMU tests share."""
