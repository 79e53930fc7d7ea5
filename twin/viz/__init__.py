"""Visualisation of the twin: meshcat (live and recorded HTML) and matplotlib plots.

Physics never imports this package. ``twin.viz.plots`` holds the figures (matplotlib, Agg).
"""
import warnings

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat  # noqa: F401

from .scene import DRIFT_EXAGGERATION, EXAGGERATION, MAX_FPS, MAX_FRAMES, Scene, frame_indices
from .server import MeshcatServer, ServerError, shared_server
from .viewer import RecordingWindow, export_html, run_viewer, view

__all__ = ["DRIFT_EXAGGERATION", "EXAGGERATION", "MAX_FPS", "MAX_FRAMES", "MeshcatServer", "RecordingWindow", "Scene",
           "ServerError", "export_html", "frame_indices", "run_viewer", "shared_server", "view"]
