"""The coordinator side of the campaign runner: spec, strategies, store, executors, loop, CLI, results."""

__version__ = "0.1.0"
