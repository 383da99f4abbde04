"""The ``haoi`` command line."""
