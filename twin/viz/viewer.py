"""Views of a facility and a run: live in meshcat, or one self-contained HTML file.

`export_html` needs no server: a `RecordingWindow` keeps the scene in-process the way meshcat's
server keeps it (one object, transform, property list and animation per node) and writes the
same base64 msgpack commands the server's static export writes (the animation last, see
`twin.viz.server.scene_commands`), into a page that carries
meshcat's viewer script, so the file plays offline (Animations > default > time in the
viewer's controls is the time slider).
"""
from __future__ import annotations

import contextlib
import html as html_text
import io
import sys
import time
import warnings
from pathlib import Path

import umsgpack

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    from meshcat.servers.tree import SceneTree, find_node
    from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

from ..files import write_atomic
from .scene import DRIFT_EXAGGERATION, EXAGGERATION, MAX_FPS, MAX_FRAMES, Scene
from .server import MeshcatServer, scene_commands, shared_server

__all__ = ["RecordingWindow", "export_html", "recording_visualizer", "run_viewer", "view"]


class RecordingWindow:
    """A meshcat window without a server: keeps the scene tree for `static_html`."""

    def __init__(self):
        self.tree = SceneTree()

    def send(self, command) -> None:
        data = command.lower()
        kind = data["type"]
        node = find_node(self.tree, [p for p in data["path"].split("/") if p])
        packed = umsgpack.packb(data)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        else:
            raise ValueError(f"RecordingWindow: command '{kind}' is not supported")

    def commands(self) -> list[bytes]:
        """The scene's msgpack commands (`twin.viz.server.scene_commands`)."""
        return scene_commands(self.tree)

    def static_html(self, *, title: str = "twin", caption: str = "") -> str:
        """A self-contained page: meshcat's viewer script, the commands, a caption overlay."""
        script = (Path(VIEWER_ROOT) / "main.min.js").read_text()
        commands = "".join(create_command(c) for c in self.commands())
        return _PAGE.format(title=html_text.escape(title), caption=html_text.escape(caption),
                            script=script, commands=commands)


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#twin-caption {{ position: fixed; left: 8px; bottom: 8px; font: 15px sans-serif; color: #222;
  background: rgba(255, 255, 255, 0.8); padding: 3px 6px; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="twin-caption">{caption}</div>
<script>
{script}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
</script>
</body>
</html>
"""


def recording_visualizer() -> meshcat.Visualizer:
    """A meshcat.Visualizer over a `RecordingWindow` (``vis.window``)."""
    return meshcat.Visualizer(window=RecordingWindow())


def export_html(facility, result=None, path=None, *, exaggeration: float = EXAGGERATION,
                drift_exaggeration: float = DRIFT_EXAGGERATION, max_fps: float = MAX_FPS,
                max_frames: int = MAX_FRAMES, play: bool = True):
    """Write the facility (and the run ``result``, as an animation) to one HTML file.

    Parameters
    ----------
    facility : twin.Facility
    result : twin.Result, optional
        The run to animate; without it the facility is drawn at its static equilibrium.
    path : path-like
        The file to write (atomically).
    exaggeration : float
        Scale of the reaction mass's motion about the equilibrium [-] (table at true scale).
    drift_exaggeration : float
        Scale of a specimen's storey drifts about the equilibrium [-] (its floors animated).
    max_fps : float
        Highest frame rate kept [1/s]; max_frames : int, most frames kept [-] (see
        `twin.viz.scene.frame_indices`).
    play : bool
        Start playing when the page opens.

    Returns the path written.
    """
    if path is None:
        raise ValueError("export_html: path is required")
    vis = recording_visualizer()
    scene = Scene(vis, facility, exaggeration=exaggeration, drift_exaggeration=drift_exaggeration,
                  equilibrium=None if result is None else result.equilibrium)
    caption = scene.caption
    if result is not None:
        animation = scene.animation(result, max_fps=max_fps, max_frames=max_frames)
        vis.set_animation(animation, play=play, repetitions=1)
        caption += (f"; {result.record_name} x{result.scale:g}, {animation.duration:.2f} s in "
                    f"{animation.n_frames} frames (Open Controls > Animations for the time slider)")
    page = vis.window.static_html(title=caption, caption=caption)
    return write_atomic(path, lambda f: f.write(page))


def view(facility, result=None, *, html=None, exaggeration: float = EXAGGERATION,
         drift_exaggeration: float = DRIFT_EXAGGERATION, server: MeshcatServer | None = None,
         max_fps: float = MAX_FPS, max_frames: int = MAX_FRAMES):
    """Show a facility (and a run) in meshcat.

    With ``html``, write the self-contained page there (`export_html`) and return its path.
    Otherwise draw into ``server`` (default: this process's `shared_server`), load the run as
    an animation, and return the `Scene` (``scene.vis.url()`` is the page to open).
    ``exaggeration``, ``drift_exaggeration`` [-]: as in `export_html`.
    """
    if html is not None:
        return export_html(facility, result, html, exaggeration=exaggeration,
                           drift_exaggeration=drift_exaggeration, max_fps=max_fps, max_frames=max_frames)
    server = server or shared_server()
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; callers say it
        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
    vis.delete()
    scene = Scene(vis, facility, exaggeration=exaggeration, drift_exaggeration=drift_exaggeration,
                  equilibrium=None if result is None else result.equilibrium)
    if result is not None:
        vis.set_animation(scene.animation(result, max_fps=max_fps, max_frames=max_frames),
                          play=True, repetitions=1)
    return scene


def run_viewer(facility, result=None, *, exaggeration: float = EXAGGERATION,
               drift_exaggeration: float = DRIFT_EXAGGERATION, duration: float | None = None,
               stream=None) -> None:
    """What ``twin view`` does: start a server, draw, print the URL, serve until Ctrl-C (or
    ``duration`` [s]), then stop the server. ``exaggeration``, ``drift_exaggeration`` [-]: as
    in `export_html`."""
    stream = stream or sys.stdout
    with MeshcatServer() as server:
        scene = view(facility, result, exaggeration=exaggeration, drift_exaggeration=drift_exaggeration,
                     server=server)
        print(f"meshcat viewer: {server.web_url}  ({scene.caption}; Ctrl-C to stop)",
              file=stream, flush=True)
        deadline = None if duration is None else time.monotonic() + duration
        try:
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
