"""The ``kinid`` command line, one module per command group."""
