"""The top layer: the `fxsmc` command line and the workflow's step functions (ARCHITECTURE.md)."""
