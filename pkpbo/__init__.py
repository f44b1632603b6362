r"""The ``pkpbo`` command line: composes the planner and the preference model."""
