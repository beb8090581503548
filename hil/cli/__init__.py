"""The ``hil-bench`` command line: one module per subcommand (``cmd_<name>.py``)."""
