"""The ``lag-hw`` command line. Each command lives in its own module and imports heavy packages lazily."""
