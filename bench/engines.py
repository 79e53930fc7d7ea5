"""The twin's two kernels against MuJoCo and Drake, on one facility and one record.

    python bench/engines.py [--repeat 5] [--sweep 1000] [--only table,springs,sweep]

EUCENTRE (24 springs + 24 dashpots), El Centro 1940 (53.7 s), stroke drive, from the static
equilibrium. Needs the ``[bench]`` extra (``pip install ".[bench]"``: mujoco, drake); an
engine that is not installed is reported and left out.

- table: wall time of one run (median of ``--repeat``; the twin's `simulate` whole, the
  engines' stepping loop after their model is built) and its error, max |Q - Q_ref| over
  the run divided by the peak |Q_ref - Q_eq|, worst of Q1..Q4, against a reference from the
  compiled kernel at rtol 1e-12 (checked against the Python kernel at rtol 1e-10).
  MuJoCo and Drake see the same bodies (a planar chain: x, y, rotation of the reaction mass
  at its centre of gravity, the table's slide) and compute the soil, the oil column and the
  drive in Python at each evaluation (MuJoCo: mjcb_passive, at each RK4 stage; Drake: a
  LeafSystem into the plant's generalised-force port, sampled once per discrete step).
- springs: the compiled kernel's cost with 4 to 400 springs (+ as many dashpots) whose sums
  are those of the 4-element set (n/4 copies, coefficient / (n/4)): the same dynamics, so the
  same steps; closed-form soil and the per-element route.
- sweep: ``--sweep`` runs of `twin.sweep` (record scale 0.5..2) on its two worker processes.
"""
import argparse
import os
import resource
from importlib.metadata import version
import statistics
import time

import numpy as np

import twin
from twin import kernels
from twin.drive import slide_force
from twin.dynamics import REACTION_MASS_JOINT, TABLE_JOINT
from twin.force_elements import soil_wrench

DRIVE = "stroke"


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--sweep", type=int, default=1000)
    parser.add_argument("--only", default="table,springs,sweep")
    args = parser.parse_args()
    if kernels.load()[0] is None:
        raise SystemExit(f"bench: {kernels.load()[1]}")
    parts = args.only.split(",")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    if "table" in parts:
        table(args.repeat)
    if "springs" in parts:
        springs(args.repeat)
    if "sweep" in parts:
        sweep(args.sweep)


# ------------------------------------------------------------------ side by side

def table(repeat):
    facility, record = twin.Facility.eucentre(), twin.el_centro()
    reference = twin.simulate(facility, record, drive=DRIVE, rtol=1e-12)
    check = twin.simulate(facility, record, drive=DRIVE, rtol=1e-10, kernel="python")
    print(f"\n{facility.name}, {record.name}, {record.duration:.1f} s, drive {DRIVE}; reference: "
          f"compiled kernel at rtol 1e-12 (Python kernel at rtol 1e-10 within "
          f"{error(check.q, reference):.1e} of it)")
    rows = []
    for kernel in ("compiled", "python"):
        for rtol in (1e-6, 1e-5):
            wall, result = timed(repeat, lambda: twin.simulate(facility, record, drive=DRIVE,
                                                               rtol=rtol, kernel=kernel))
            rows.append((f"twin {kernel}, dopri5 rtol {rtol:g}", wall, error(result.q, reference),
                         result.stats["rhs_evaluations"]))
    for engine in (mujoco_run, drake_run):
        try:
            rows.extend(engine(facility, record, reference, repeat))
        except ImportError as err:
            rows.append((f"{engine.__name__}: not installed ({err})", float("nan"), float("nan"), 0))
    drake = [r[1] for r in rows if r[0].startswith("Drake") and "5 ms" in r[0]]
    print(f"{'engine, integrator':<46}{'wall [s]':>10}{'rel. error':>12}{'evaluations':>13}"
          f"{'vs Drake 5 ms':>15}")
    for name, wall, err, evaluations in rows:
        ratio = f"{drake[0] / wall:.1f}x" if drake and np.isfinite(wall) else ""
        print(f"{name:<46}{wall:>10.3f}{err:>12.1e}{evaluations:>13d}{ratio:>15}")


def error(q, reference) -> float:
    """max |Q - Q_ref| over the run / peak |Q_ref - Q_eq|, worst component of Q1..Q4."""
    peak = np.abs(reference.q - reference.equilibrium).max(axis=0)
    return float((np.abs(np.asarray(q) - reference.q).max(axis=0) / peak).max())


def timed(repeat, run, best=False):
    """Median (or, for cost ratios on a shared machine, the least) wall time of ``repeat`` runs."""
    walls, result = [], None
    for _ in range(repeat):
        started = time.perf_counter()
        result = run()
        walls.append(time.perf_counter() - started)
    return (min(walls) if best else statistics.median(walls)), result


class Loads:
    """The soil, oil column and drive as generalised forces on (Q1, Q2, Q3, Q4), Python floats."""

    def __init__(self, facility, record):
        self.q_eq = twin.static_equilibrium(facility)
        self.command_at = twin.make_drive(facility, record, DRIVE).command_at
        self.K, self.C = facility.spring_sums, facility.dashpot_sums
        self.k4, self.d4 = facility.oil_column_stiffness, facility.oil_column_damping

    def __call__(self, t, x, y, th, z, xd, yd, w, zd):
        fx, fy, mz = soil_wrench(self.K, self.C, x, y, np.cos(th), np.sin(th), xd, yd, w)
        return fx, fy, mz, slide_force(self.command_at(t), z, zd, self.k4, self.d4)


def bodies(facility):
    """(mass, centre of gravity in the joint frame, 3x3 inertia about it, joint placement) x 2."""
    m = facility.model
    return [(m.inertias[j].mass, m.inertias[j].lever.copy(), m.inertias[j].inertia.copy(),
             m.jointPlacements[j].translation.copy()) for j in (REACTION_MASS_JOINT, TABLE_JOINT)]


# ------------------------------------------------------------------ MuJoCo

def mujoco_xml(facility, timestep):
    (m1, c1, I1, _), (m2, c2, I2, p2) = bodies(facility)

    def inertial(mass, com, inertia):
        full = " ".join(f"{v:.17g}" for v in (inertia[0, 0], inertia[1, 1], inertia[2, 2],
                                               inertia[0, 1], inertia[0, 2], inertia[1, 2]))
        return (f'<inertial pos="{com[0]:.17g} {com[1]:.17g} {com[2]:.17g}" mass="{mass:.17g}" '
                f'fullinertia="{full}"/>')
    return f"""<mujoco model="{facility.name}">
  <option timestep="{timestep}" integrator="RK4" gravity="0 {-facility.gravity} 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="reaction_mass">
      <joint name="Q1" type="slide" axis="1 0 0"/>
      <joint name="Q2" type="slide" axis="0 1 0"/>
      <joint name="Q3" type="hinge" axis="0 0 1"/>
      {inertial(m1, c1, I1)}
      <body name="table" pos="{p2[0]:.17g} {p2[1]:.17g} {p2[2]:.17g}">
        <joint name="Q4" type="slide" axis="1 0 0"/>
        {inertial(m2, c2, I2)}
      </body>
    </body>
  </worldbody>
</mujoco>"""


def mujoco_run(facility, record, reference, repeat):
    import mujoco

    loads = Loads(facility, record)
    rows = []
    for timestep in (0.001, 0.0025):
        model = mujoco.MjModel.from_xml_string(mujoco_xml(facility, timestep))
        data = mujoco.MjData(model)
        steps_per_sample = round(record.dt / timestep)

        def passive(m, d):
            q, v = d.qpos, d.qvel
            d.qfrc_passive[:] += loads(d.time, q[0], q[1], q[2], q[3], v[0], v[1], v[2], v[3])

        def run():
            mujoco.mj_resetData(model, data)
            data.qpos[:] = loads.q_eq
            q = np.empty((record.n, 4))
            q[0] = data.qpos
            for i in range(1, record.n):
                mujoco.mj_step(model, data, nstep=steps_per_sample)
                q[i] = data.qpos
            return q

        mujoco.set_mjcb_passive(passive)
        try:
            wall, q = timed(repeat, run)
        finally:
            mujoco.set_mjcb_passive(None)
        rows.append((f"MuJoCo {mujoco.__version__}, RK4 {timestep * 1e3:g} ms", wall,
                     error(q, reference), 4 * (record.n - 1) * steps_per_sample))
    return rows


# ------------------------------------------------------------------ Drake

def drake_run(facility, record, reference, repeat):
    from pydrake.all import (BasicVector, DiagramBuilder, FixedOffsetFrame, LeafSystem,
                             MultibodyPlant, PlanarJoint, PrismaticJoint, ResetIntegratorFromFlags,
                             RigidTransform, RotationalInertia, Simulator, SpatialInertia)

    loads = Loads(facility, record)
    (m1, c1, I1, _), (m2, c2, I2, p2) = bodies(facility)
    rows = []
    for time_step in (0.005, 0.001, 0.0):
        builder = DiagramBuilder()
        plant = builder.AddSystem(MultibodyPlant(time_step=time_step))

        def body(name, mass, com, inertia):
            rot = RotationalInertia(inertia[0, 0], inertia[1, 1], inertia[2, 2],
                                    inertia[0, 1], inertia[0, 2], inertia[1, 2])
            return plant.AddRigidBody(name, SpatialInertia.MakeFromCentralInertia(mass, com, rot))
        reaction_mass = body("reaction_mass", m1, c1, I1)
        table_body = body("table", m2, c2, I2)
        planar = plant.AddJoint(PlanarJoint("soil", plant.world_frame(), reaction_mass.body_frame()))
        slide_frame = plant.AddFrame(FixedOffsetFrame("slide_origin", reaction_mass.body_frame(),
                                                      RigidTransform(p2)))
        slide = plant.AddJoint(PrismaticJoint("slide", slide_frame, table_body.body_frame(),
                                              [1.0, 0.0, 0.0]))
        plant.mutable_gravity_field().set_gravity_vector([0.0, -facility.gravity, 0.0])
        plant.Finalize()
        if plant.num_velocities() != 4 or planar.position_start() != 0 or slide.position_start() != 3:
            raise RuntimeError("drake: unexpected coordinate order")

        class Soil(LeafSystem):
            def __init__(self):
                super().__init__()
                self.state = self.DeclareVectorInputPort("state", 8)
                self.DeclareVectorOutputPort("force", BasicVector(4), self.calc)

            def calc(self, context, output):
                s = self.state.Eval(context)
                output.SetFromVector(loads(context.get_time(), *s))

        soil = builder.AddSystem(Soil())
        builder.Connect(plant.get_state_output_port(), soil.state)
        builder.Connect(soil.get_output_port(0), plant.get_applied_generalized_force_input_port())
        diagram = builder.Build()

        counts = {}

        def run():
            simulator = Simulator(diagram)
            if time_step == 0.0:  # continuous plant: error-controlled RK3 at dopri5's accuracy
                ResetIntegratorFromFlags(simulator, "runge_kutta3", record.dt).set_target_accuracy(1e-6)
            counts["simulator"] = simulator
            context = simulator.get_mutable_context()
            plant.SetPositions(plant.GetMyMutableContextFromRoot(context), loads.q_eq)
            simulator.Initialize()
            plant_context = plant.GetMyContextFromRoot(context)
            q = np.empty((record.n, 4))
            q[0] = loads.q_eq
            for i in range(1, record.n):
                simulator.AdvanceTo(record.t[i])
                q[i] = plant.GetPositions(plant_context)
            return q

        wall, q = timed(repeat, run)
        label = f"discrete {time_step * 1e3:g} ms" if time_step else "continuous, RK3 accuracy 1e-6"
        steps = (round(record.duration / time_step) if time_step else
                 counts["simulator"].get_integrator().get_num_derivative_evaluations())
        rows.append((f"Drake {version('drake')}, {label}", wall, error(q, reference), steps))
    return rows


# ------------------------------------------------------------------ springs

def soil_of(n, facility):
    """n springs and n dashpots: n/4 copies of a 4-element set with EUCENTRE's totals."""
    rows = []
    for es in (facility.springs, facility.dashpots):
        horizontal = np.isclose(es.angle, 0.0)
        base = []
        for group, angle in ((horizontal, 0.0), (~horizontal, np.pi / 2)):
            x_rms = np.sqrt(np.mean(es.position[group, 0] ** 2))  # keeps sum k x^2
            y = es.position[group, 1].mean()
            k = es.coefficient[group].sum() / 2
            base += [(-x_rms, y, angle, k), (x_rms, y, angle, k)]
        copies = n // 4
        rows.append([(x, y, a, k / copies) for _ in range(copies) for (x, y, a, k) in base])
    return rows


def springs(repeat):
    eucentre, record = twin.Facility.eucentre(), twin.el_centro()
    (m1, _, I1, _), (m2, c2, I2, p2) = bodies(eucentre)
    print(f"\nsoil cost, compiled kernel, {record.duration:.1f} s, rtol 1e-6 (same sums: same steps), "
          f"integration only, least of {repeat}")
    print(f"{'springs + dashpots':>20}{'closed form [s]':>17}{'per element [s]':>17}"
          f"{'evaluations':>13}")
    base = None
    for n in (4, 40, 400):
        spring_rows, dashpot_rows = soil_of(n, eucentre)
        facility = twin.Facility.from_parameters(
            m1, I1[2, 2], m2, I2[2, 2], table_offset=(p2 + c2)[:2], springs=spring_rows,
            dashpots=dashpot_rows, oil_column_stiffness=eucentre.oil_column_stiffness,
            oil_column_damping=eucentre.oil_column_damping, gravity=eucentre.gravity)
        drive = twin.make_drive(facility, record, DRIVE)
        q_eq = twin.static_equilibrium(facility)
        atol = 1e-6 * kernels.StateLayout.of(facility).default_atol_scale()
        walls = []
        for per_element in (False, True):
            kernel = kernels.CompiledKernel(facility, drive, q_eq, per_element=per_element)
            wall, _ = timed(repeat, lambda: kernel.run(record.t, np.zeros(8), 1e-6, atol), best=True)
            walls.append(wall)
        base = base or walls[0]
        print(f"{n:>10} + {n:<7}{walls[0]:>17.4f}{walls[1]:>17.4f}{kernel.stats['rhs_evaluations']:>13d}"
              f"   closed form x{walls[0] / base:.2f} of 4")


# ------------------------------------------------------------------ sweep

def sweep(n):
    """``n`` runs of `twin.sweep` (record scale drawn in 0.5..2) on its pool of 2 processes."""
    facility, record = twin.Facility.eucentre(), twin.el_centro()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    runs = twin.sweep(facility, {"scale": (0.5, 2.0)}, record, samples=n, max_workers=2,
                      progress=False)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers, ended with the pool
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    failed = int(np.count_nonzero(runs.failed))
    # CPU time says what two free cores would take when other work shares the machine
    print(f"\nsweep: twin.sweep, {n} runs of {record.duration:.1f} s (scale 0.5..2, stroke drive), "
          f"2 processes: {wall:.1f} s wall, {cpu:.1f} s CPU in the workers ({cpu / n:.3f} s per "
          f"run; / 2 cores = {cpu / 2:.1f} s); {failed} failed; load average "
          f"{os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
