"""Benchmarks behind ``gsl bench TARGET``. Each module defines NAME, HELP, add_arguments(parser) and
run(args) -> dict (JSON-serialisable). Timings belong here, never in tests."""
