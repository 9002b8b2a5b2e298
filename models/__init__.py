"""MJCF models (installed as ``gsl_mujoco.models``). ``path(name)`` gives a model file's path."""
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent


def path(name: str) -> Path:
    """Absolute path of a model file shipped in this folder, e.g. ``path("quadrotor.xml")``."""
    p = MODELS_DIR / name
    if not p.is_file():
        known = sorted(f.name for f in MODELS_DIR.glob("*.xml"))
        raise FileNotFoundError(f"model {name!r} not found in {MODELS_DIR}; shipped models: {known}")
    return p
