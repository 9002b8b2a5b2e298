"""Plume world benchmark: ``python bench/plume.py [--device cuda]`` prints the JSON of ``gsl bench plume``."""
from gsl_mujoco.benchmarks.plume import main

raise SystemExit(main())
