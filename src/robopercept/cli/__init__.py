"""The ``robopercept`` command-line interface."""
