"""Shared test helpers: an independent two-body reference for the core tests (numpy only, no
twin code), and the bundled EUCENTRE facility and short records.

`TwoBody` writes out, by hand, the mechanics the twin gets from Pinocchio and its closed-form
soil: reaction mass I (CG at (Q1, Q2), angle Q3) and table II (CG at
r_II = Q + R(Q3) (a + Q4, b), same angle), soil elements with the elongation of the paper's
Eq. (22), the oil column k4, d4 and the actuator force F on Q4. The equations of motion are
Lagrange's, M(Q) Q'' + m_II J^T J' Q' = f, with J = d r_II / dQ (2 x 4).
"""
import decimal
import functools
import json
from dataclasses import dataclass
from datetime import datetime
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

QUARTER_TURN = np.array([[0.0, -1.0], [1.0, 0.0]])

# --------------------------------------------------------------------------- order of the run

# Tests that take seconds each, the longest first (measured with --durations on 2 cores), started
# right after the notebooks.
LONG = (
    "test_dashboard.py::test_browser",
    "test_docs.py::test_site_builds_strict",
    "test_docs.py::test_generated_figures_hold",
    "test_viz.py::test_browser_plays_the_exported_file",
    "test_compensation.py::test_servo_meets_the_bar",
    "test_estimation.py::test_measured_force_as_input_is_unbiased_where_the_record_drive_is_wrong",
    "test_viz.py::test_browser_shows_the_frame_leaning_with_its_drifts",
    "test_estimation.py::test_estimate_recovers_the_soil_consistently",
    "test_viz.py::test_run_plots_are_pngs_of_the_run",
    "test_estimation.py::test_cli_estimate_with_the_measured_force",
    "test_servo_linear.py::test_frequency_response_of_a_coarsely_sampled_record",
    "test_compensation.py::test_cli_writes_the_drive_history_and_plots",
    "test_compensation.py::test_linear_identification_of_the_servo",
    "test_cli.py::test_simulate_plots_and_animation",
    "test_cli.py::test_servo_drive_on_el_centro",
    "test_simulation.py::test_energy_is_conserved_without_dissipation",
    "test_viz.py::test_run_plots_of_a_frame_run_add_the_specimen_figures",
    "test_compensation.py::test_replay_reproduces_the_final_fidelity",
    "test_estimation.py::test_measured_force_linear_between_samples_is_biased",
    "test_estimation.py::test_cli_estimate",
    "test_servo_linear.py::test_frequency_response_at_the_runs_level_matches_a_stronger_noise_run",
    "test_compensation.py::test_yielding_specimen_is_identified_at_low_level_and_says_so",
    "test_viz.py::test_cli_like_runs_leave_no_server",
    "test_analytic.py::test_printed_equations_differ_from_derived_exactly_by_the_errata_terms",
    "test_servo_linear.py::test_frequency_response_matches_the_nonlinear_twins_h1",
    "test_sweep.py::test_dask_cluster_executor_gives_the_same_table",
    "test_viz.py::test_browser_shows_the_live_viewer",
    "test_estimation.py::test_smoother_beats_the_filter",
    "test_kernel.py::test_compiled_matches_python_on_eucentre_el_centro",
    "test_simulation.py::test_energy_lost_equals_the_dissipation_integral",
    "test_estimation.py::test_rts_smoother_is_the_batch_map_solution_of_the_linear_twin",
)


def notebook_seconds(path: Path) -> float:
    """Wall time [s] of a notebook's cells at its last execution (nbclient records it)."""
    total = 0.0
    for cell in json.loads(path.read_text())["cells"]:
        stamps = cell.get("metadata", {}).get("execution", {})
        if "iopub.execute_input" in stamps and "shell.execute_reply" in stamps:
            start, end = (datetime.fromisoformat(stamps[k].replace("Z", "+00:00"))
                          for k in ("iopub.execute_input", "shell.execute_reply"))
            total += (end - start).total_seconds()
    return total


def pytest_collection_modifyitems(items):
    """The longest first, so that the parallel workers (pytest-xdist hands items out in this
    order) finish together: the notebooks by their last run's time, then the tests of `LONG`."""
    def rank(item):
        notebook = item.callspec.params.get("path") if item.originalname == "test_notebook_runs" else None
        if notebook is not None:
            return (0, -notebook_seconds(notebook))
        where = [k for k, name in enumerate(LONG) if name in item.nodeid]
        return (1, where[0]) if where else (2, 0)

    items.sort(key=rank)


def rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


@dataclass
class TwoBody:
    """Parameters in SI (see `twin.Facility.from_parameters`); elements are rows (x, y, angle, k or c)."""

    m1: float
    I1: float
    m2: float
    I2: float
    table_offset: tuple
    springs: list
    dampers: list
    k4: float = 0.0
    d4: float = 0.0
    gravity: float = 9.81

    def facility(self):
        from twin import Facility

        return Facility.from_parameters(self.m1, self.I1, self.m2, self.I2, self.table_offset,
                                        self.springs, self.dampers, self.k4, self.d4, self.gravity)

    # --- kinematics of the table's centre of gravity ---
    def table_position(self, q):
        a, b = self.table_offset
        return q[:2] + rotation(q[2]) @ np.array([a + q[3], b])

    def jacobian(self, q):
        """J = d r_II / dQ (2 x 4)."""
        a, b = self.table_offset
        R = rotation(q[2])
        return np.column_stack([(1.0, 0.0), (0.0, 1.0),
                                QUARTER_TURN @ R @ np.array([a + q[3], b]), R[:, 0]])

    def jacobian_rate(self, q, qd):
        """dJ/dt (2 x 4)."""
        a, b = self.table_offset
        R = rotation(q[2])
        arm = R @ np.array([a + q[3], b])
        slide = R[:, 0]
        return np.column_stack([(0.0, 0.0), (0.0, 0.0),
                                -arm * qd[2] + QUARTER_TURN @ slide * qd[3],
                                QUARTER_TURN @ slide * qd[2]])

    def table_acceleration(self, q, qd, qdd):
        return self.jacobian(q) @ qdd + self.jacobian_rate(q, qd) @ qd

    def mass_matrix(self, q):
        J = self.jacobian(q)
        M = self.m2 * J.T @ J
        M += np.diag([self.m1, self.m1, self.I1 + self.I2, 0.0])
        return M

    # --- soil: Eq. (22) elongation u = n . (Q + (R - I) p) and its gradient ---
    @staticmethod
    def element_terms(rows, q):
        """Per element: elongation u, gradient du/dQ (4,), and |n.Q|, |(R - I) p . n| for scales."""
        R = rotation(q[2])
        out = []
        for x, y, angle, coefficient in rows:
            n, p = np.array([np.cos(angle), np.sin(angle)]), np.array([x, y])
            u = n @ q[:2] + n @ ((R - np.eye(2)) @ p)
            grad = np.array([n[0], n[1], n @ (QUARTER_TURN @ R @ p), 0.0])
            out.append((coefficient, u, grad))
        return out

    def spring_energy(self, q):
        return sum(0.5 * k * u * u for k, u, _ in self.element_terms(self.springs, q))

    def dissipation(self, q, qd):
        """Power dissipated by the dashpots and the oil column [W]."""
        rates = [(c, grad @ qd) for c, _, grad in self.element_terms(self.dampers, q)]
        return sum(c * r * r for c, r in rates) + self.d4 * qd[3] ** 2

    def energy(self, q, qd):
        """T + V_gravity + V_springs + k4 Q4^2 / 2 [J] (rigid-body T, gravity along -y)."""
        v_table = self.jacobian(q) @ qd
        kinetic = (0.5 * self.m1 * (qd[0] ** 2 + qd[1] ** 2) + 0.5 * self.m2 * v_table @ v_table
                   + 0.5 * (self.I1 + self.I2) * qd[2] ** 2)
        gravity = self.gravity * (self.m1 * q[1] + self.m2 * self.table_position(q)[1])
        return kinetic + gravity + self.spring_energy(q) + 0.5 * self.k4 * q[3] ** 2

    def force_terms(self, q, qd, actuator_force):
        """Every generalised force term on (Q1..Q4), one row each, the bias -m2 J^T J' Q' included."""
        J = self.jacobian(q)
        terms = [-self.m2 * J.T @ (self.jacobian_rate(q, qd) @ qd),
                 -self.gravity * (np.array([0.0, self.m1, 0.0, 0.0]) + self.m2 * J[1])]
        terms += [-k * u * grad for k, u, grad in self.element_terms(self.springs, q)]
        terms += [-c * (grad @ qd) * grad for c, _, grad in self.element_terms(self.dampers, q)]
        for value in (actuator_force, -self.k4 * q[3], -self.d4 * qd[3]):
            terms.append(np.array([0.0, 0.0, 0.0, value]))
        return np.array(terms)

    def accelerations(self, q, qd, actuator_force=0.0):
        """Q'' and a per-component scale |M^-1| sum|terms| (what round-off in the terms can reach)."""
        M = self.mass_matrix(q)
        terms = self.force_terms(q, qd, actuator_force)
        qdd = np.linalg.solve(M, terms.sum(axis=0))
        scale = np.abs(np.linalg.inv(M)) @ np.abs(terms).sum(axis=0)
        return qdd, scale


def random_elements(rng, count, coefficient_decades, spread=5.0):
    """Rows (x [m], y [m], angle [rad], coefficient) with log-uniform coefficients."""
    return [(*rng.uniform(-spread, spread, 2), rng.uniform(-np.pi, np.pi),
             10 ** rng.uniform(*coefficient_decades)) for _ in range(count)]


def random_two_body(rng, *, springs=4, dampers=3, gravity=9.81) -> TwoBody:
    """Random geometry: masses over decades, eccentric table, springs and dashpots anywhere."""
    m1, m2 = 10 ** rng.uniform(3, 6), 10 ** rng.uniform(2, 5)
    return TwoBody(m1=m1, I1=m1 * 10 ** rng.uniform(-1, 2), m2=m2, I2=m2 * 10 ** rng.uniform(-1, 1),
                   table_offset=tuple(rng.uniform(-3, 3, 2)),
                   springs=random_elements(rng, springs, (4, 8)),
                   dampers=random_elements(rng, dampers, (2, 6)),
                   k4=10 ** rng.uniform(4, 8), d4=10 ** rng.uniform(2, 5), gravity=gravity)


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


@pytest.fixture(scope="session")
def eucentre():
    """The bundled EUCENTRE facility (immutable, so one for the whole session)."""
    import twin

    return twin.Facility.eucentre()


# a made-up small table: a 2 t platen, a first-order linear valve, P control at 2 V/cm
SMALL_TABLE = Path(__file__).parent / "data" / "small_table.toml"
SHARED_RECORDS = Path(__file__).resolve().parents[2] / "shared" / "records"  # ../shared's PEER files, when present


@pytest.fixture(scope="session")
def small_table():
    """tests/data/small_table.toml (immutable, so one for the whole session)."""
    import twin

    return twin.Facility.from_files(None, SMALL_TABLE)


@pytest.fixture(scope="session")
def el_centro_compensation():
    """`twin.compensate` of the bundled El Centro on EUCENTRE with its defaults (servo drive, noise
    identification), run once for the tests that read it (test_compensation's bar, test_docs'
    figures): they are marked ``xdist_group("el_centro_compensation")`` so one worker runs both."""
    import twin

    return twin.compensate(twin.Facility.eucentre(), twin.el_centro(), drive="servo")


@pytest.fixture(scope="session")
def chromium():
    """One headless Chromium (`browser.Chromium`) for the screenshots and DOM dumps of
    test_viz and test_dashboard: their tests are in ``xdist_group("chromium")``, so one worker
    starts it, once (a start costs ~2 CPU s)."""
    from browser import Chromium

    browser = Chromium()
    yield browser
    browser.close()


def record_head(seconds):
    """The first ``seconds`` [s] of the bundled El Centro record."""
    import twin

    full = twin.el_centro()
    n = int(round(seconds / full.dt)) + 1
    return twin.Record(dt=full.dt, acc=full.acc[:n], name=f"{full.name} (0-{seconds:g} s)", source=full.source)


# --------------------------------------------------------------------------- specimen URDFs


def link(name, mass=1000.0, com="0 0 0", inertia=(10.0, 10.0, 10.0)):
    """A URDF link with an inertial (mass [kg], centre of mass, principal inertias [kg m^2])."""
    ixx, iyy, izz = inertia
    return (f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial></link>\n')


def joint(name, kind, parent, child, xyz="0 1 0", rpy="0 0 0", axis="1 0 0",
          limit='<limit lower="-1" upper="1" velocity="2" effort="1e6"/>'):
    """A URDF joint from ``parent`` to ``child``."""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}</joint>\n')


def with_extra(*elements) -> str:
    """The bundled URDF with ``elements`` (links, joints) added."""
    from twin.facility import bundled_model

    text = bundled_model("urdf/eucentre.urdf").read_text()
    return text.replace("</robot>", "".join(elements) + "</robot>")


def two_storey(ma=8000.0, mb=5000.0):
    """A two-storey frame: storey a slides along x on the table, storey b along x on storey a."""
    return with_extra(link("storey_a", ma), link("storey_b", mb),
                      joint("drift_a", "prismatic", "table", "storey_a", xyz="0 3.5 0"),
                      joint("drift_b", "prismatic", "storey_a", "storey_b", xyz="0 3.0 0"))


# --------------------------------------------------------------------------- derivatives

def central_difference(fun, x, steps):
    """Central differences of ``fun`` at ``x`` with a step per component: (n_out x len(x))."""
    columns = []
    for j, h in enumerate(steps):
        e = np.zeros_like(x)
        e[j] = h
        columns.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.column_stack(columns)


def column_error(analytic, numeric):
    """Largest error of each column relative to that column's largest entry."""
    scale = np.maximum(np.abs(analytic).max(axis=0), 1e-300)
    return np.abs(analytic - numeric).max(axis=0) / scale


def lsim_of_stroke_drive(model, reference):
    """The outputs (n_times x outputs) of a stroke-driven linear model (inputs r, r') under a
    `twin.ReferenceMotion`, at its samples: the model with r and r' as two more states,
    ``(r, r')' = (r', a_r)``, driven by a_r, which is linear between samples, so that lsim's
    first-order hold is exact and r, r' are the exact integrals the drive follows."""
    from scipy.signal import StateSpace, lsim

    n = model.A.shape[0]
    assert model.B.shape[1] == 2, "a stroke-driven model's inputs are (r, r')"
    A = np.block([[model.A, model.B], [np.zeros((2, n)), np.array([[0.0, 1.0], [0.0, 0.0]])]])
    B = np.concatenate([np.zeros((n + 1, 1)), [[1.0]]])
    C = np.hstack([model.C, model.D])
    x0 = np.concatenate([np.zeros(n), [reference.disp[0], reference.vel[0]]])
    return lsim(StateSpace(A, B, C, np.zeros((C.shape[0], 1))), reference.acc, reference.t, X0=x0)[1]


def h1_estimate(reference, response, dt, *, nperseg=2048, band=(1.0, 20.0), coherence_above=0.98):
    """``(f, H1)`` of ``response`` per ``reference`` (Welch cross over auto spectrum, ``nperseg``
    samples a segment, sample interval ``dt`` [s]) at the frequencies of ``band`` [Hz] where the
    coherence passes ``coherence_above``."""
    from scipy import signal

    f, cross = signal.csd(reference, response, fs=1 / dt, nperseg=nperseg)
    _, auto = signal.welch(reference, fs=1 / dt, nperseg=nperseg)
    _, coherence = signal.coherence(reference, response, fs=1 / dt, nperseg=nperseg)
    keep = (f >= band[0]) & (f <= band[1]) & (coherence > coherence_above)
    return f[keep], cross[keep] / auto[keep]


def servo_drive(facility, record, **options):
    """`twin.make_drive` for "servo" with its gains resolved as `twin.simulate` resolves them (the
    facility's, or `twin.default_tuning`'s), for the kernels built directly in tests."""
    from dataclasses import replace

    from twin.analysis.linearize import tuned_servo
    from twin.drive import make_drive

    drive = make_drive(facility, record, "servo", **options)
    return replace(drive, servo=tuned_servo(facility, drive.servo))



def meshcat_replay(web_url: str, quiet: float = 1.0) -> list:
    """The commands (unpacked) a browser connecting to the meshcat server at ``web_url`` is sent
    now: meshcat's replay of its scene tree, read until ``quiet`` seconds pass without one."""
    import asyncio

    import tornado.websocket
    import umsgpack

    async def replay(url):
        socket = await tornado.websocket.websocket_connect(url)
        messages = []
        try:
            while True:
                messages.append(await asyncio.wait_for(socket.read_message(), quiet))
        except asyncio.TimeoutError:
            socket.close()
        return [umsgpack.unpackb(m) for m in messages]

    return asyncio.run(replay(web_url.replace("http://", "ws://").replace("/static/", "/")))


def exact_integrals(dt, acc, times):
    """(d [m], v [m/s], a [m/s^2]) at ``times`` [s] of the acceleration ``acc`` [m/s^2] sampled
    every ``dt`` [s] from t = 0 and linear between the samples, from rest at t = 0: Cauchy's
    formula in 50-digit decimals, each value rounded to a float once."""
    with decimal.localcontext(PRECISE):
        h, a, v_at, moment_at = _prefix(float(dt), np.asarray(acc, dtype=float).tobytes())
        n = len(a)
        out = np.empty((len(times), 3))
        for row, time in enumerate(np.asarray(times, dtype=float).tolist()):
            t = Decimal(time)
            k = min(max(int(t / h), 0), n - 2)
            tau, slope = t - k * h, (a[k + 1] - a[k]) / h
            v = v_at[k] + a[k] * tau + slope * tau * tau / 2
            moment = (moment_at[k] + k * h * (a[k] * tau + slope * tau * tau / 2) + a[k] * tau * tau / 2
                      + slope * tau * tau * tau / 3)
            out[row] = float(t * v - moment), float(v), float(a[k] + slope * tau)
    return out.T


PRECISE = decimal.Context(prec=50)  # the cancellation t v - int s a loses ~3 digits of them


@functools.lru_cache(maxsize=16)
def _prefix(dt, acc_bytes):
    """h, the samples, int_0^t_k a ds and int_0^t_k s a ds at the samples, in `PRECISE`."""
    h = Decimal(dt)
    a = [Decimal(x) for x in np.frombuffer(acc_bytes).tolist()]  # floats convert exactly
    v_at, moment_at = [Decimal(0)], [Decimal(0)]
    for i in range(len(a) - 1):
        area = h * (a[i] + a[i + 1]) / 2
        v_at.append(v_at[-1] + area)
        moment_at.append(moment_at[-1] + i * h * area + h * h * (a[i] + 2 * a[i + 1]) / 6)
    return h, a, v_at, moment_at
