"""Driver conformance suites: every Arm, F/T and camera driver runs the same tests.

Subclass a suite in a test module of the driver's own test folder, name the
subclass ``Test...`` and fill the hooks; see each suite's docstring.
"""
