"""twin.viz: the meshcat scene, the HTML export, the server's lifecycle, the plots, and what a
real (headless Chromium) browser shows of the live viewer and of the exported file."""
import base64
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import matplotlib.image
import numpy as np
import psutil
import pytest
import umsgpack

import twin
from twin import viz
from twin.force_elements import element_forces
from twin.sensors import point_kinematics
from twin.viz import plots
from browser import PX, PX2, needs_chromium
from conftest import meshcat_replay

# twin.viz.scene is imported in the tests that use it: its imports (meshcat, pinocchio.visualize)
# cost ~0.6 s, which every worker would pay at collection.
EXAGGERATION = 500.0
DRIFT_EXAGGERATION = 30.0  # not the default (10), so a drawing that ignores the option fails
FRAME = dict(masses=[20e3, 20e3, 15e3], stiffnesses=[3e7, 2.5e7, 2e7], damping_ratio=0.02)


@pytest.fixture(scope="module")
def facility():
    return twin.Facility.eucentre()


@pytest.fixture(scope="module")
def run(facility):
    return twin.simulate(facility, twin.el_centro(), t_end=6.0)


@pytest.fixture(scope="module")
def exported(run, tmp_path_factory):
    path = tmp_path_factory.mktemp("html") / "run.html"
    return viz.export_html(run.facility, run, path, exaggeration=EXAGGERATION)


@pytest.fixture(scope="module")
def frame_facility():
    return twin.Facility.eucentre().with_specimen(twin.ShearFrame(**FRAME))


@pytest.fixture(scope="module")
def frame_run(frame_facility):
    return twin.simulate(frame_facility, twin.el_centro(), t_end=6.0)


@pytest.fixture(scope="module")
def yielding_run():
    # Bouc-Wen storeys: z saturates at (A / (beta + gamma))^(1/n) = 10 mm, El Centro's drifts reach ~13 mm
    law = twin.BoucWen(alpha=0.1, n=1, beta=50, gamma=50)
    facility = twin.Facility.eucentre().with_specimen(twin.ShearFrame(**FRAME, hysteresis=law))
    return twin.simulate(facility, twin.el_centro(), t_end=6.0)


@pytest.fixture(scope="module")
def frame_exported(frame_run, tmp_path_factory):
    path = tmp_path_factory.mktemp("html") / "frame.html"
    return viz.export_html(frame_run.facility, frame_run, path, exaggeration=EXAGGERATION,
                       drift_exaggeration=DRIFT_EXAGGERATION)


def embedded_commands(html: str) -> list[dict]:
    """The msgpack commands a static meshcat page replays, decoded."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def float32s(ext) -> np.ndarray:
    assert ext.type == 0x17  # meshcat's Float32Array extension
    return np.frombuffer(ext.data, dtype=np.float32)


def animation_of(commands) -> dict:
    """path -> {track name: (times, values (n_frames x width))} of the one set_animation."""
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    out = {}
    for clip in animations[0]["animations"]:
        tracks = {}
        for track in clip["clip"]["tracks"]:
            times, values = float32s(track["times"]), float32s(track["values"])
            tracks[track["name"]] = (times, values.reshape(times.size, -1))
        out[clip["path"]] = tracks
    return out


def listening_ports(pid) -> set:
    try:
        return {c.laddr for c in psutil.Process(pid).net_connections() if c.status == psutil.CONN_LISTEN}
    except psutil.NoSuchProcess:
        return set()


def port_listened(port: int, parent_pid: int) -> bool:
    """Whether ``port`` is still listened on by anything but another parent's meshcat server (a
    test in the other xdist worker may start one on the port a stopped server freed)."""
    others = {pid for pid, parent in meshcat_servers().items() if parent != str(parent_pid)}
    return any(c.laddr.port == port and c.status == psutil.CONN_LISTEN and c.pid not in others
               for c in psutil.net_connections(kind="tcp"))


def url_port(url: str) -> int:
    return int(re.search(r":(\d+)", url.split("//", 1)[1]).group(1))


def wait_gone(pid, timeout=10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
            return True
        time.sleep(0.05)
    return False


def meshcat_servers() -> dict:
    """pid -> the --parent-pid argument of every meshcat server process running."""
    out = {}
    for p in psutil.process_iter(["cmdline"]):
        cmd = p.info["cmdline"] or []
        if "--parent-pid" in cmd[:-1]:
            out[p.pid] = cmd[cmd.index("--parent-pid") + 1]
    return out


def servers_of(parent_pid) -> list:
    """meshcat server processes started for ``parent_pid`` (by their --parent-pid argument)."""
    return [pid for pid, parent in meshcat_servers().items() if parent == str(parent_pid)]


# --- scene ------------------------------------------------------------------------------------

def test_frame_indices_follow_the_decimation_rule():
    t = np.arange(1501) * 0.01  # 15 s at 100 Hz
    keep = viz.frame_indices(t, max_fps=25.0, max_frames=600)
    assert keep.size == 376 and keep[0] == 0 and keep[-1] == 1500  # floor(15 x 25) + 1
    assert np.ptp(np.diff(keep)) <= 1  # evenly spread
    assert viz.frame_indices(t, max_fps=25.0, max_frames=100).size == 100
    assert viz.frame_indices(t[:11], max_fps=1000.0).size == 11  # never more than the samples
    with pytest.raises(ValueError, match="max_fps = 0"):
        viz.frame_indices(t, max_fps=0)
    with pytest.raises(ValueError, match="max_frames = 1"):
        viz.frame_indices(t, max_frames=1)


def test_exaggeration_scales_the_reaction_mass_not_the_stroke(facility, run):
    from twin.viz import viewer
    vis = viewer.recording_visualizer()
    scene = viz.Scene(vis, facility, exaggeration=EXAGGERATION, equilibrium=run.equilibrium)
    q = run.q[::50]
    poses = scene.poses(q)
    rm_node, table_node = scene.body_nodes()[:2]
    rm_pos, rm_quat = poses[rm_node][:2]
    table_pos = poses[table_node][0]
    dev = q - run.equilibrium
    # the drawn reaction mass: equilibrium + exaggeration x deviation (its CG is the joint origin)
    np.testing.assert_allclose(rm_pos[:, :2], run.equilibrium[:2] + EXAGGERATION * dev[:, :2], atol=1e-9)
    drawn_angle = 2 * np.arctan2(rm_quat[:, 2], rm_quat[:, 3])
    np.testing.assert_allclose(drawn_angle, run.equilibrium[2] + EXAGGERATION * dev[:, 2], atol=1e-9)
    # the table, seen from the drawn reaction mass, sits at its true stroke Q4
    c, s = np.cos(drawn_angle), np.sin(drawn_angle)
    rel = table_pos[:, :2] - rm_pos[:, :2]
    along = c * rel[:, 0] + s * rel[:, 1]
    joint_x = facility.model.jointPlacements[2].translation[0]
    np.testing.assert_allclose(along - joint_x, q[:, 3], atol=1e-9)
    with pytest.raises(ValueError, match="exaggeration = -1"):
        viz.Scene(vis, facility, exaggeration=-1)


def test_root_turns_the_y_up_model_to_z_up(facility):
    from twin.viz.scene import Y_UP_TO_Z_UP
    from twin.viz import viewer
    vis = viewer.recording_visualizer()
    viz.Scene(vis, facility)
    root = [c for c in map(umsgpack.unpackb, vis.window.commands())
            if c["type"] == "set_transform" and c["path"] == "/meshcat/twin"]
    matrix = np.array(root[0]["matrix"]).reshape(4, 4).T  # meshcat sends column-major
    np.testing.assert_allclose(matrix, Y_UP_TO_Z_UP)
    np.testing.assert_allclose(matrix[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-15)  # model up -> z


def test_element_colours_follow_the_element_forces(facility, run):
    from twin.viz.scene import force_colours
    from twin.viz import viewer
    vis = viewer.recording_visualizer()
    scene = viz.Scene(vis, facility, equilibrium=run.equilibrium)
    colours = scene.colours(run.q, run.qd)
    springs, dashpots, _ = element_forces(facility.springs, facility.dashpots, run.q, run.qd)
    static = element_forces(facility.springs, facility.dashpots, run.equilibrium, np.zeros(4))[0][0]
    green, neutral, red = np.array([0.05, 0.6, 0.1]), np.array([0.95, 0.93, 0.55]), np.array([0.85, 0.05, 0.05])
    for element in scene.elements:
        force = (springs - static if element.family == "springs" else dashpots)[:, element.index]
        rgb = colours[element.node]
        # compression (< 0) makes the colour greener (g - r up) than neutral, tension redder
        greener = (rgb[:, 1] - rgb[:, 0]) - (neutral[1] - neutral[0])
        big = np.abs(force) > 0.2 * np.abs(force).max()
        assert np.all(np.sign(greener[big]) == -np.sign(force[big])), element.node
    np.testing.assert_allclose(force_colours([-2.0, 0.0, 1.0], 1.0), [green, neutral, red])


def test_export_holds_every_kept_frame(run, exported):
    from twin.viz.scene import shown_coordinates
    from twin.viz import viewer
    html = exported.read_text()
    commands = embedded_commands(html)
    assert commands[-1]["type"] == "set_animation"  # after the objects its colour tracks bind to
    keep = viz.frame_indices(run.t)
    animation = animation_of(commands)
    assert len(animation) == 3 + 24 + 24 + 4  # bodies, springs, dashpots, sensors
    for path, tracks in animation.items():
        for name, (times, values) in tracks.items():
            assert times.size == keep.size, (path, name)
            np.testing.assert_allclose(times, run.t[keep] - run.t[0], atol=1e-5)  # float32 [s]
    # the table's drawn origin: the point (joint + Q4) of the drawn reaction mass (sensors' route)
    shown = shown_coordinates(run.q[keep], run.equilibrium, EXAGGERATION)
    joint = run.facility.model.jointPlacements[2].translation[:2]
    origin = point_kinematics(shown, 0 * shown, 0 * shown, np.column_stack([joint[0] + run.q[keep, 3],
                                                                            np.full(keep.size, joint[1])]))[0]
    table = animation["/meshcat/twin/facility/visuals/table_0"][".position"][1]
    np.testing.assert_allclose(table[:, :2], origin, atol=2e-6)  # float32: ~7 digits of 3 m
    assert f"x{EXAGGERATION:g}" in re.search(r"<title>(.*)</title>", html).group(1)
    size = exported.stat().st_size
    script = (Path(viewer.VIEWER_ROOT) / "main.min.js").stat().st_size
    # ~3.5 kB of base64 float32 keyframes per frame for 55 nodes, on top of the viewer script
    assert size < script + 6000 * keep.size, size


def test_export_equals_meshcat_servers_own_static_export(facility, run):
    """The in-process recording replays the same commands as the server's `static_html`."""
    import meshcat

    class Tee:
        def __init__(self, *windows):
            self.windows = windows

        def send(self, command):
            for w in self.windows:
                w.send(command)

    recorder = viz.RecordingWindow()
    with viz.MeshcatServer() as server:
        live = meshcat.Visualizer(zmq_url=server.zmq_url)
        vis = meshcat.Visualizer(window=Tee(recorder, live.window))
        scene = viz.Scene(vis, facility, equilibrium=run.equilibrium)
        vis.set_animation(scene.animation(run, max_frames=20))
        served = live.static_html()
    ours = Counter(map(base64.b64encode, recorder.commands()))
    theirs = Counter(re.findall(rb'base64,([A-Za-z0-9+/=]+)"', served.encode()))
    assert ours == theirs and len(ours) > 50


def test_view_to_html_draws_the_facility_at_rest(facility, tmp_path):
    path = viz.view(facility, html=tmp_path / "facility.html", exaggeration=200)
    commands = embedded_commands(path.read_text())
    assert not [c for c in commands if c["type"] == "set_animation"]
    table = [c for c in commands if c["type"] == "set_transform"
             and c["path"] == "/meshcat/twin/facility/visuals/table_0"]
    at_rest = twin.static_equilibrium(facility)
    joint = facility.model.jointPlacements[2].translation
    # at the equilibrium the drawing is true to scale: the table's origin is the reaction-mass
    # point (joint x + Q4, joint y) at the equilibrium's Q1, Q2, Q3 (column-major matrix)
    origin = point_kinematics(at_rest, np.zeros(4), np.zeros(4), (joint[0] + at_rest[3], joint[1]))[0][0]
    np.testing.assert_allclose(np.array(table[0]["matrix"])[12:14], origin, atol=1e-12)
    assert "x200" in path.read_text()


def test_export_of_a_two_body_facility_without_dashpots_or_sensors(tmp_path):
    facility = twin.Facility.from_parameters(
        1e6, 1e7, 1e5, 1e5, (1.0, 2.0), springs=[(-3.0, -1.0, 0.0, 1e8), (3.0, -1.0, math.pi / 2, 1e8)],
        oil_column_stiffness=1e7, oil_column_damping=1e5)
    result = twin.simulate(facility, twin.el_centro(), t_end=1.0)
    commands = embedded_commands(viz.export_html(result.facility, result, tmp_path / "two_body.html").read_text())
    animation = animation_of(commands)
    assert sorted(animation) == ["/meshcat/twin/facility/visuals/reaction_mass_0",
                                 "/meshcat/twin/facility/visuals/table_0",
                                 "/meshcat/twin/soil/springs/0", "/meshcat/twin/soil/springs/1"]


def drawn_floors(result, keep, exaggeration, drift_exaggeration):
    """The drawn top plate (n_frames x 2), floors' origins (n_floors x n_frames x 2), drifts
    (n_frames x n_floors) and Q1..Q4 (n_frames x 4), by the sensors' route (`point_kinematics`
    of the drawn reaction mass), not Pinocchio's: the top plate's point (table joint + Q4 + the
    first storey's offset, at height 0) plus the drawn drifts summed along the table, at the
    floors' heights."""
    from twin.viz.scene import shown_coordinates
    facility, frame = result.facility, result.facility.structure
    names = [name for name, _ in twin.results.coordinates(facility)]
    columns = [names.index(j) for j in frame.joints]
    eq = result.equilibrium[columns]
    drawn = eq + drift_exaggeration * (result.specimen_response.drift[keep] - eq)  # the drift x factor
    shown = shown_coordinates(result.q[keep], result.equilibrium, exaggeration)[:, :4]
    model = facility.model
    table = model.jointPlacements[2].translation[:2]
    first = model.jointPlacements[model.getJointId(frame.joints[0])].translation[:2]
    plate = table + first - (0.0, frame.heights[0])

    def at(along, height):
        p = np.column_stack([plate[0] + shown[:, 3] + along, np.full(len(keep), plate[1] + height)])
        return point_kinematics(shown, 0 * shown, 0 * shown, p)[0]

    origins = [at(drawn[:, :i + 1].sum(axis=1), h) for i, h in enumerate(frame.heights)]
    return at(0.0, 0.0), np.array(origins), drawn, shown


def test_export_animates_the_frames_floors_with_exaggerated_drifts(frame_run, frame_exported):
    html = frame_exported.read_text()
    commands = embedded_commands(html)
    animation = animation_of(commands)
    keep = viz.frame_indices(frame_run.t)
    floors = [f"/meshcat/twin/facility/visuals/floor_{i}_0" for i in (1, 2, 3)]
    columns = [f"/meshcat/twin/specimen/columns/{i}/{side}" for i in (1, 2, 3) for side in ("left", "right")]
    assert set(floors + columns) <= set(animation)
    assert len(animation) == 2 + 3 + 6 + 24 + 24 + 4  # the frame's floors replace the rigid payload
    plate, origins, drawn, shown = drawn_floors(frame_run, keep, EXAGGERATION, DRIFT_EXAGGERATION)
    assert np.abs(drawn[:, 0] - frame_run.equilibrium[4]).max() > 0.2  # ~1 cm x 30: a visible lean
    # float32 keyframes: ~7 digits of coordinates up to ~13 m
    position = [animation[node][".position"][1] for node in floors]
    for node, drawn_origin, pos in zip(floors, origins, position):
        np.testing.assert_allclose(pos[:, :2], drawn_origin, atol=5e-6, err_msg=node)
    # each floor sits the drawn drift (drift x factor) along the drawn table beyond the one below
    c, s = np.cos(shown[:, 2]), np.sin(shown[:, 2])
    below = [plate] + [p[:, :2] for p in position[:-1]]
    for i, (pos, under) in enumerate(zip(position, below)):
        rel = pos[:, :2] - under
        np.testing.assert_allclose(c * rel[:, 0] + s * rel[:, 1], drawn[:, i], atol=5e-6)
    # a column spans its storey: length hypot(storey height, drawn drift)
    heights = np.diff([0.0, *frame_run.facility.structure.heights])
    for i in range(3):
        length = animation[columns[2 * i]][".scale"][1][:, 0]
        np.testing.assert_allclose(length, np.hypot(heights[i], drawn[:, i]), atol=5e-6)
    assert f"specimen drifts x{DRIFT_EXAGGERATION:g}" in re.search(r"<title>(.*)</title>", html).group(1)


def test_floors_carry_their_number_and_the_caption_the_factor(frame_facility, facility):
    from twin.viz.scene import _text_png
    from twin.viz import viewer
    vis = viewer.recording_visualizer()
    scene = viz.Scene(vis, frame_facility, drift_exaggeration=12.5)
    assert scene.caption.endswith("specimen drifts x12.5")
    labels = {c["path"]: c["object"] for c in map(umsgpack.unpackb, vis.window.commands())
              if c["type"] == "set_object" and c["path"].endswith("/label")}
    for i, node in enumerate(scene.floor_nodes(), start=1):
        assert node == f"twin/facility/visuals/floor_{i}_0"
        image = labels[f"/meshcat/{node}/label"]["images"][0]["url"]
        assert image == "data:image/png;base64," + base64.b64encode(_text_png(f"floor {i}")[0]).decode()
    rigid = viz.Scene(viewer.recording_visualizer(), facility)
    assert rigid.floor_nodes() == [] and "drifts" not in rigid.caption
    with pytest.raises(ValueError, match="drift_exaggeration = 0"):
        viz.Scene(vis, frame_facility, drift_exaggeration=0)
    with pytest.raises(ValueError, match=r"equilibrium: shape \(4,\), expected \(7,\)"):
        viz.Scene(vis, frame_facility, equilibrium=np.zeros(4))


def test_physics_never_imports_the_viewer():
    code = ("import sys, twin; twin.simulate(twin.Facility.eucentre(), twin.el_centro(), t_end=0.1); "
            "print(sorted(m for m in sys.modules if m.startswith(('twin.viz', 'meshcat'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_failed_export_leaves_no_file(run, tmp_path):
    path = tmp_path / "bad.html"
    with pytest.raises(ValueError, match="exaggeration = nan"):
        viz.export_html(run.facility, run, path, exaggeration=math.nan)
    with pytest.raises(ValueError, match="max_frames = 0"):
        viz.export_html(run.facility, run, path, max_frames=0)
    assert list(tmp_path.iterdir()) == []


# --- server lifecycle -------------------------------------------------------------------------

def test_server_starts_reuses_and_stops_cleanly():
    server = viz.MeshcatServer().start()
    pid = server.pid
    try:
        ports = listening_ports(pid)
        assert {a.ip for a in ports} == {"127.0.0.1"} and len(ports) == 2  # zmq + web, loopback only
        assert {a.port for a in ports} == {url_port(server.zmq_url), url_port(server.web_url)}
        assert server.start().pid == pid  # reused while running
    finally:
        server.stop()
    assert wait_gone(pid, 1.0)
    assert not any(port_listened(a.port, os.getpid()) for a in ports)


def test_live_server_replays_the_animation_after_the_objects(facility, run):
    """A browser that connects after the run was loaded gets the animation last (meshcat's own
    server replays the root's animation first, before the meshes its colour tracks bind to)."""
    with viz.MeshcatServer() as server:
        viz.view(facility, run, server=server)
        commands = meshcat_replay(server.web_url)
    kinds = [c["type"] for c in commands]
    assert kinds.count("set_animation") == 1 and kinds[-1] == "set_animation"
    assert kinds.count("set_object") == 3 + 24 + 24 + 4 + 1  # bodies, elements, sensors, label


def _child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE,
                            text=True, cwd=Path(__file__).parent.parent)


def test_killed_parent_leaves_no_server():
    parent = _child("""
        import time, twin.viz as viz
        s = viz.MeshcatServer().start()
        print(s.pid, s.web_url, flush=True)
        time.sleep(60)
    """)
    try:
        pid, url = parent.stdout.readline().split()
    finally:
        parent.kill()  # SIGKILL: no atexit, no handler runs in the parent
        parent.wait()
    assert wait_gone(int(pid), 5.0), "the server outlived its SIGKILLed parent"
    assert not port_listened(url_port(url), parent.pid)


def test_cli_like_runs_leave_no_server():
    # what `twin view` does, run to its end and ended by SIGTERM (a shell's kill), side by side
    parents = {stop: _child(f"""
        import twin, twin.viz as viz
        viz.run_viewer(twin.Facility.eucentre(), duration={stop})
    """) for stop in ("1.0", "None")}
    try:
        seen = {}
        for stop, parent in parents.items():
            url = re.search(r"http://\S+", parent.stdout.readline()).group(0)
            assert url.startswith("http://127.0.0.1:")
            seen[stop] = (url, servers_of(parent.pid))
            assert len(seen[stop][1]) == 1
        parents["None"].send_signal(signal.SIGTERM)
        assert parents["None"].wait(30) == 128 + signal.SIGTERM  # our handler ran: SystemExit(143)
        assert parents["1.0"].wait(30) == 0
        for stop, (url, (server,)) in seen.items():
            assert wait_gone(server, 5.0) and not port_listened(url_port(url), parents[stop].pid), stop
    finally:
        for parent in parents.values():
            parent.kill()  # no-op once exited; the servers follow a killed parent
            parent.wait()


# --- plots ------------------------------------------------------------------------------------

def test_run_plots_are_pngs_of_the_run(run, tmp_path):
    paths = plots.save_run_plots(run, tmp_path / "plots")
    names = {p.stem for p in paths}
    assert names == {"coordinates", "actuator", "sensors", "table_motion", "spectra"}
    for p in paths:
        image = matplotlib.image.imread(p)
        assert image.shape[0] > 200 and image.std() > 0.01, p  # a drawn PNG, not a blank one
    fig = plots.coordinates_figure(run)
    np.testing.assert_array_equal(fig.axes[3].lines[0].get_ydata(), 1e3 * (run.q[:, 3] - run.equilibrium[3]))
    fig = plots.table_motion_figure(run)
    np.testing.assert_array_equal(fig.axes[0].lines[1].get_ydata(), run.table_acceleration[:, 0])


def test_specimen_figure_plots_the_floors_against_time(frame_run, run):
    fig = plots.specimen_figure(frame_run)
    displacement, acceleration = fig.axes
    s = frame_run.specimen_response
    for i in range(3):
        np.testing.assert_array_equal(displacement.lines[i].get_ydata(), 1e3 * s.displacement[:, i])
        np.testing.assert_array_equal(acceleration.lines[i].get_ydata(), s.floor_acceleration[:, i])
        np.testing.assert_array_equal(displacement.lines[i].get_xdata(), frame_run.t)
    np.testing.assert_array_equal(acceleration.lines[3].get_ydata(), s.base_acceleration)
    assert [line.get_label() for line in acceleration.lines] == ["floor 1", "floor 2", "floor 3", "top plate"]
    with pytest.raises(ValueError, match="specimen_figure: the run of EUCENTRE.* has no flexible specimen"):
        plots.specimen_figure(run)
    with pytest.raises(ValueError, match="hysteresis_figure: .* has no flexible specimen"):
        plots.hysteresis_figure(run)


@pytest.mark.parametrize("which", ["frame_run", "yielding_run"])
def test_hysteresis_figure_plots_each_storeys_force_against_its_drift(which, request):
    result = request.getfixturevalue(which)
    fig = plots.hysteresis_figure(result)
    s = result.specimen_response
    assert [ax.get_title() for ax in fig.axes] == ["storey 1", "storey 2", "storey 3"]
    for i, ax in enumerate(fig.axes):
        loop = ax.lines[0]
        np.testing.assert_array_equal(loop.get_xdata(), 1e3 * s.drift[:, i])
        np.testing.assert_array_equal(loop.get_ydata(), 1e-3 * s.storey_force[:, i])
    # the loop is the storey's restoring force: springs, plus the modal damping's row C u' (the
    # storeys' rates from result.qd); without hysteresis the rest is k u to round-off; with Bouc-Wen
    # it is alpha k u + (1 - alpha) k z, |z| <= (A / (beta + gamma))^(1/n) = 10 mm, a flattened loop
    frame = result.facility.structure
    names = [name for name, _ in twin.results.coordinates(result.facility)]
    rates = result.qd[:, [names.index(j) for j in frame.joints]]
    restoring = 1e3 * np.array([ax.lines[0].get_ydata() for ax in fig.axes]).T - rates @ frame.damping_matrix().T
    u, k = 1e-3 * np.array([ax.lines[0].get_xdata() for ax in fig.axes]).T, np.asarray(frame.stiffnesses)
    if frame.hysteresis is None:
        np.testing.assert_allclose(restoring, k * u, rtol=0, atol=1e-9 * np.abs(k * u).max())
    else:
        alpha = np.array([law.alpha for law in frame.hysteresis])
        hysteretic = np.abs(restoring - alpha * k * u) / ((1 - alpha) * k)  # |z| [m]
        assert hysteretic.max() <= 0.01 * (1 + 1e-9) and hysteretic[:, 0].max() > 0.006, hysteretic.max(axis=0)
        # yielded: the first storey's peak force well below the elastic k u_max
        assert np.abs(restoring[:, 0]).max() < 0.7 * k[0] * np.abs(u[:, 0]).max()


def test_run_plots_of_a_frame_run_add_the_specimen_figures(frame_run, tmp_path):
    paths = plots.save_run_plots(frame_run, tmp_path / "plots")
    assert {p.stem for p in paths} == {"coordinates", "actuator", "sensors", "table_motion", "spectra",
                                       "specimen", "hysteresis"}
    for p in paths:
        image = matplotlib.image.imread(p)
        assert image.shape[0] > 200 and image.std() > 0.01, p


def test_spectra_plot_the_records_spectra(run):
    fig = plots.spectra_figure(run)
    dt = run.t[1] - run.t[0]
    for line, acc in zip(fig.axes[0].lines, (run.reference_acceleration, run.table_acceleration[:, 0])):
        expected = twin.records.response_spectrum(acc, dt, plots.SPECTRUM_PERIODS, damping=0.05)
        np.testing.assert_allclose(line.get_ydata(), expected)


def test_comparison_figure_overlays_runs_and_names_bad_channels(facility, run):
    half = twin.simulate(facility, twin.el_centro(), scale=0.5, t_end=2.0)
    fig = plots.comparison_figure({"x1": run, "x0.5": half}, channels=("Q4", "actuator_force"))
    assert [len(ax.lines) for ax in fig.axes] == [2, 2]
    np.testing.assert_array_equal(fig.axes[1].lines[1].get_ydata(), half.actuator_force)
    with pytest.raises(ValueError, match="channel 'Q5'"):
        plots.comparison_figure({"x1": run}, channels=("Q5",))


# --- in a real browser (tests/browser.py) -------------------------------------------------------

def regions(image):
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    table_blue = (b > 120) & (b > r + 70) & (b > g + 40)  # URDF rgba 0.20 0.35 0.75, lit
    concrete = (np.abs(r - g) < 12) & (np.abs(g - b) < 16) & (r > 100) & (r < 200)  # 0.62 0.62 0.60
    green = (g > r + 60) & (g > b + 60)  # springs and dashpots in compression
    return table_blue, concrete, green


def check_scene(image):
    """The reaction mass across the middle, the table on top of it, right of its centre (the
    table's centre sits 3 m towards +x on the 24 m block)."""
    blue, grey, _ = regions(image)
    assert blue.sum() > 3000 * PX2 and grey.sum() > 60000 * PX2, (blue.sum(), grey.sum())
    by, bx = np.nonzero(blue)
    gy, gx = np.nonzero(grey)
    assert np.ptp(gx) > 0.5 * image.shape[1]  # the 24 m block spans most of the view
    assert by.mean() < gy.mean() and abs(np.percentile(by, 98) - np.percentile(gy, 2)) < 15 * PX
    assert 0.05 < (bx.mean() - gx.mean()) / np.ptp(gx) < 0.25  # 3 m / 24 m = 0.125


@needs_chromium
@pytest.mark.xdist_group("chromium")  # one browser for the session's pages (conftest.py)
def test_browser_shows_the_live_viewer(facility, run, chromium, tmp_path):
    with viz.MeshcatServer() as server:
        viz.view(facility, run, server=server, exaggeration=EXAGGERATION)  # drawn, then animated
        image = chromium.screenshot(server.web_url, tmp_path / "live.png", budget_ms=4000)
    check_scene(image)


def paused_at(page: Path, t: float, out: Path) -> Path:
    """A copy of an exported page that pauses its animation at ``t`` [s] once loaded."""
    out.write_text(page.read_text().replace(
        "</body>", "<script>setTimeout(function () { viewer.animator.pause(); "
                   f"viewer.animator.seek({t}); }}, 800);</script></body>"))
    return out


@needs_chromium
@pytest.mark.xdist_group("chromium")
def test_browser_plays_the_exported_file(run, exported, chromium, tmp_path):
    rest = chromium.screenshot(paused_at(exported, 0.0, tmp_path / "rest.html").as_uri(), tmp_path / "rest.png")
    check_scene(rest)
    assert regions(rest)[2].sum() < 50 * PX2  # at t = 0 no element is loaded beyond its static force
    # at the largest reaction-mass excursion the compressed springs turn green
    peak = float(run.t[np.argmax(np.abs(run.q[:, 0] - run.equilibrium[0]))])
    at_peak = chromium.screenshot(paused_at(exported, peak, tmp_path / "peak.html").as_uri(), tmp_path / "peak.png")
    check_scene(at_peak)
    assert regions(at_peak)[2].sum() > 500 * PX2, "no element is drawn in compression at the peak"
    # left alone, the page plays: a few (virtual) seconds in, the elements have changed colour
    playing = chromium.screenshot(exported.as_uri(), tmp_path / "playing.png")
    check_scene(playing)
    changed = np.abs(playing - rest).max(axis=2) > 30
    soil = slice(round(400 * PX), round(560 * PX))  # image rows of the soil elements (from the screenshots)
    assert changed[soil].sum() > 1000 * PX2


def floor_pixels_mask(image):
    """The frame's orange floors (URDF rgba 0.85 0.55 0.25, lit), above the table's top (below
    it, soil elements in tension are orange too)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    orange = (r > 120) & (r > g + 30) & (g > b + 30) & (b < 120)
    orange[np.nonzero(regions(image)[0])[0].min():] = False
    return orange


def floor_pixels(image):
    """Image columns of the orange floors, per floor from the top (the orange bands separated
    by empty rows)."""
    orange = floor_pixels_mask(image)
    rows = np.nonzero(orange.any(axis=1))[0]
    bands = np.split(rows, np.nonzero(np.diff(rows) > 5)[0] + 1)
    return [np.nonzero(orange[band])[1] for band in bands]


@needs_chromium
@pytest.mark.xdist_group("chromium")
def test_browser_shows_the_frame_leaning_with_its_drifts(frame_run, frame_exported, chromium, tmp_path):
    rest = chromium.screenshot(paused_at(frame_exported, 0.0, tmp_path / "rest.html").as_uri(), tmp_path / "rest.png")
    top = frame_run.specimen_response.displacement[:, 2]
    k = int(np.argmax(np.abs(top)))
    at = float(frame_run.t[k] - frame_run.t[0])
    peak = chromium.screenshot(paused_at(frame_exported, at, tmp_path / "peak.html").as_uri(), tmp_path / "peak.png")
    at_rest, at_peak = floor_pixels(rest), floor_pixels(peak)
    assert len(at_rest) == len(at_peak) == 3 and min(map(len, at_rest)) > 200 * PX2  # three floors drawn
    table_columns = np.nonzero(regions(rest)[0])[1]
    assert all(table_columns.min() < f.mean() < table_columns.max() for f in at_rest)  # over it
    # at the peak the top floor has moved against the bottom one by the drawn 30 x (top minus bottom
    # displacement, ~2.4 cm) ~ 0.7 m, ~25 px at a 1200 px view's ~35 px/m (the 24 m block spans ~840 px);
    # the table's stroke moves both alike and the drawn rocking adds < 0.1 m at 9 m. Perspective
    # offsets the floors alike in both images (measured 8 px), so the change is the lean; 15 px
    # is more than a 10x drawing gives (~8 px), towards the sign of the displacement (+x is right);
    # all in pixels of 1200 px, x PX in this window
    lean = [(f[0].mean() - f[-1].mean()) for f in (at_rest, at_peak)]
    relative = top[k] - frame_run.specimen_response.displacement[k, 0]
    assert np.sign(lean[1] - lean[0]) == np.sign(relative) and abs(lean[1] - lean[0]) > 15 * PX, (lean, relative)


# --- the notebooks' figures -------------------------------------------------------------------

def test_histories_figure_draws_each_curve_and_names_bad_shapes():
    t = np.linspace(0.0, 2.0, 201)
    panels = {"Q3 [rad]": {"a": np.sin(t), "b": np.cos(t)}, "Q4 [m]": {"a": t**2}}
    fig = plots.histories_figure(t, panels, ncols=2, xlim=(0.5, 1.5))
    assert [len(ax.lines) for ax in fig.axes if ax.get_visible()] == [2, 1]
    np.testing.assert_array_equal(fig.axes[0].lines[1].get_ydata(), np.cos(t))
    np.testing.assert_array_equal(fig.axes[1].lines[0].get_xdata(), t)
    assert fig.axes[1].get_ylabel() == "Q4 [m]" and fig.axes[0].get_xlim() == (0.5, 1.5)
    with pytest.raises(ValueError, match=r"panel 'Q4 \[m\]' 'b': shape \(200,\)"):
        plots.histories_figure(t, {"Q4 [m]": {"a": t, "b": t[:-1]}})
    with pytest.raises(ValueError, match="no panels"):
        plots.histories_figure(t, {})


def test_design_model_figure_shows_q1_in_mm_and_q3_in_microradians():
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([1e-3 * t, 1e-6 * t**2])
    fig = plots.design_model_figure(t, {"RK": q, "FFT": 2 * q})
    assert [ax.get_ylabel() for ax in fig.axes] == ["Q1 [mm]", "Q3 [µrad]"]
    np.testing.assert_allclose(fig.axes[0].lines[1].get_ydata(), 2e3 * q[:, 0])
    np.testing.assert_allclose(fig.axes[1].lines[0].get_ydata(), 1e6 * q[:, 1])
    assert len(plots.design_model_figure(t, {"RK": q}, coordinates=("Q1",)).axes) == 1
    with pytest.raises(ValueError, match=r"coordinates \['Q2'\]"):
        plots.design_model_figure(t, {"RK": q}, coordinates=("Q2",))
    with pytest.raises(ValueError, match=r"'RK': shape \(11, 3\), expected \(n x 2\)"):
        plots.design_model_figure(t, {"RK": np.zeros((11, 3))})


def test_imposed_computed_figure_draws_the_error_against_the_imposed_history():
    t = np.linspace(0.0, 1.0, 101)
    imposed = 0.25 * np.cos(2 * np.pi * t)
    coarse, fine = imposed + 1e-3 * t, imposed + 1e-9 * t
    fig = plots.imposed_computed_figure(t, imposed, {"coarse": coarse}, errors={"fine": fine}, name="Q4", unit="m")
    top, bottom = fig.axes
    np.testing.assert_array_equal(top.lines[0].get_ydata(), imposed)
    np.testing.assert_array_equal(top.lines[1].get_ydata(), coarse)
    np.testing.assert_array_equal(bottom.lines[0].get_ydata(), np.abs(fine - imposed))
    assert bottom.get_yscale() == "log" and bottom.get_ylabel() == "|Q4 error| [m]"
    assert len(plots.imposed_computed_figure(t, imposed, {"coarse": coarse}).axes) == 1
    with pytest.raises(ValueError, match=r"errors 'fine': shape \(100,\)"):
        plots.imposed_computed_figure(t, imposed, {"coarse": coarse}, errors={"fine": fine[1:]})


def test_convergence_figure_draws_one_panel_per_column_with_the_references():
    h = np.array([0.01, 0.005, 0.0025])
    error = np.column_stack([h**4, 2 * h**4])
    fig = plots.convergence_figure({"RK4": (h, error), "short": (h[:2], error[:2])}, columns=("Q1", "Q3"),
                                   references={"h^4": (h, h**4)}, xlabel="h [s]", ylabel="error [-]")
    assert [ax.get_title() for ax in fig.axes] == ["Q1", "Q3"]
    assert all(ax.get_xscale() == ax.get_yscale() == "log" for ax in fig.axes)
    np.testing.assert_array_equal(fig.axes[1].lines[0].get_ydata(), 2 * h**4)
    np.testing.assert_array_equal(fig.axes[1].lines[1].get_xdata(), h[:2])
    np.testing.assert_array_equal(fig.axes[0].lines[2].get_ydata(), h**4)  # the reference on each panel
    one = plots.convergence_figure({"RK4": (h, h**4)}, xlabel="h [s]", ylabel="error [-]")
    np.testing.assert_array_equal(one.axes[0].lines[0].get_ydata(), h**4)
    with pytest.raises(ValueError, match=r"series have \[2\] columns, expected 1"):
        plots.convergence_figure({"RK4": (h, error)}, xlabel="h [s]", ylabel="error [-]")
    with pytest.raises(ValueError, match=r"series 'RK4': x \(3,\) and y \(2, 1\)"):
        plots.convergence_figure({"RK4": (h, h[:2])}, xlabel="h [s]", ylabel="error [-]")


def test_psa_figure_shows_the_spectra_in_the_unit_asked():
    periods = np.geomspace(0.05, 2.0, 30)
    record = twin.el_centro()
    psa = twin.records.response_spectrum(record.acc, record.dt, periods)
    fig = plots.psa_figure(periods, {"as recorded": psa, "half": 0.5 * psa}, unit="g")
    np.testing.assert_allclose(fig.axes[0].lines[1].get_ydata(), 0.5 * psa / twin.records.G)
    assert "[g]" in fig.axes[0].get_ylabel() and fig.axes[0].get_xscale() == "log"
    np.testing.assert_array_equal(plots.psa_figure(periods, {"x": psa}).axes[0].lines[0].get_ydata(), psa)
    with pytest.raises(ValueError, match=r"unit 'ft/s\^2'"):
        plots.psa_figure(periods, {"x": psa}, unit="ft/s^2")


def test_tracking_figure_overlays_achieved_on_one_reference(run):
    stroke = twin.tracking.table_tracking(run)
    dt = run.t[1] - run.t[0]
    half = twin.tracking.tracking_of(0.5 * run.table_acceleration[:, 0], run.reference_acceleration, dt)
    fig = plots.tracking_figure({"stroke": stroke, "half": half}, window=(1.0, 4.0))
    history, spectrum = fig.axes
    np.testing.assert_array_equal(history.lines[0].get_ydata(), run.reference_acceleration)
    np.testing.assert_array_equal(history.lines[2].get_ydata(), 0.5 * run.table_acceleration[:, 0])
    np.testing.assert_allclose(history.lines[1].get_xdata(), run.t - run.t[0], atol=1e-9)
    np.testing.assert_array_equal(spectrum.lines[0].get_ydata(), stroke.reference_spectrum)
    np.testing.assert_array_equal(spectrum.lines[2].get_ydata(), half.achieved_spectrum)
    assert history.get_xlim() == (1.0, 4.0)
    other = twin.tracking.tracking_of(run.reference_acceleration, 2 * run.reference_acceleration, dt)
    with pytest.raises(ValueError, match="track 'other' has another reference"):
        plots.tracking_figure({"stroke": stroke, "other": other})


def test_bode_figure_draws_magnitude_and_phase_of_each_output():
    from twin.analysis.modes import FrequencyResponse

    f = np.geomspace(0.1, 100.0, 301)  # 10 Hz at index 200
    r = f / 10.0  # one degree of freedom at 10 Hz, 5 % damping: phase -90 deg at resonance
    h = 1.0 / (1.0 - r**2 + 0.1j * r)
    response = FrequencyResponse(f, np.column_stack([h, 2 * h]), "F", ("x", "y"), ("m/N", "m/N"))
    fig = plots.bode_figure({"force -> x": response}, mode_frequencies=[10.0])
    magnitude, phase = fig.axes
    np.testing.assert_array_equal(magnitude.lines[1].get_ydata(), np.abs(2 * h))
    np.testing.assert_array_equal(phase.lines[0].get_ydata(), np.degrees(np.angle(h)))
    assert phase.lines[0].get_ydata()[200] == pytest.approx(-90.0, abs=1e-9)
    assert magnitude.get_ylabel() == "|H| [m/N]" and len(magnitude.lines) == 3  # 2 outputs + the mode
    with pytest.raises(ValueError, match="no frequency responses"):
        plots.bode_figure({})


def test_impedance_figure_draws_ratios_to_the_reference():
    from twin.analytic import design_model as dm

    f = np.linspace(0.0, 25.0, 26)
    K, C = dm.table_1_impedance(f)
    avg = dm.TABLE_1["average"]
    fig = plots.impedance_figure(f, K, C, reference_stiffness=avg.stiffness(), reference_damping=avg.damping())
    stiffness, damping = fig.axes
    assert [line.get_label() for line in stiffness.lines[:3]] == [
        "k11(f) / k11,ref", "k13(f) / k13,ref", "k33(f) / k33,ref"]
    np.testing.assert_allclose(stiffness.lines[1].get_ydata(), K[:, 0, 1] / avg.k13)
    np.testing.assert_allclose(damping.lines[2].get_ydata(), C[:, 1, 1] / avg.c33)
    assert damping.get_yscale() == "log"
    with pytest.raises(ValueError, match="reference c13 = 0"):
        plots.impedance_figure(f, K, C, reference_stiffness=avg.stiffness(), reference_damping=np.diag([1.0, 1.0]))
    with pytest.raises(ValueError, match=r"k: shapes \(26, 2, 2\) and \(3, 3\)"):
        plots.impedance_figure(f, K, C, reference_stiffness=np.eye(3), reference_damping=avg.damping())


def test_figures_show_as_png_in_a_notebook():
    fig, axes = plots.new_figure()
    axes[0, 0].plot([0.0, 1.0], [0.0, 1.0])
    png = fig._repr_png_()  # what IPython shows when a figure ends a cell
    assert png.startswith(b"\x89PNG") and len(png) > 1000
