"""Visualisation of the twin: meshcat (live and recorded HTML) and matplotlib plots.

Physics never imports this package. ``twin.viz.plots`` holds the figures (matplotlib, Agg); the
meshcat side (`scene`, `server`, `viewer`) is loaded when one of its names is first used, so the
plots do not pay for the 3-D viewer (meshcat and pinocchio.visualize cost about 1 s at import).
"""
import importlib

# name -> the module of this package that defines it
_HOMES = {"DRIFT_EXAGGERATION": "scene", "EXAGGERATION": "scene", "MAX_FPS": "scene", "MAX_FRAMES": "scene",
          "Scene": "scene", "frame_indices": "scene", "MeshcatServer": "server", "ServerError": "server",
          "shared_server": "server", "RecordingWindow": "viewer", "export_html": "viewer", "run_viewer": "viewer",
          "view": "viewer"}

__all__ = sorted(_HOMES)


def __getattr__(name):
    if name not in _HOMES:
        raise AttributeError(f"module 'twin.viz' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_HOMES))
