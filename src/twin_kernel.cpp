// twin_kernel: the twin's right-hand side and its integrator in one compiled module.
//
// The C++ mirror of the Python reference kernel (twin/kernels/python.py); what it mirrors, and
// where the Python definition lives, is listed in twin/kernels/__init__.py and cross-tested by
// tests/test_kernel.py. Term for term in the same order, so both kernels agree to round-off:
// the soil's closed-form resultant over the ten LinearSoil sums (or, per element, over the
// element arrays), the slide force, the joint elements (linear spring-dashpots, Bouc-Wen
// springs with their internal variable), the piecewise-polynomial drive command, the energy
// powers, Pinocchio's compiled ABA on the model Pinocchio's own URDF parser builds from the
// facility's URDF text, and an adaptive Dormand-Prince 5(4) integrator with Hairer's error
// norm and step-size control, as in scipy's dopri5, whose steps land on the record's samples.
//
// State (twin/kernels/state.py): z = [Q - Q_eq (nv) | Q' (nv) | internal (ni)],
// Q in the paper's coordinates: Q1, Q2, Q3 on the planar joint (world frame), then one
// coordinate per further joint (Q4 the slide, then a specimen's). Pinocchio's planar joint holds
// q = (x, y, cos th, sin th) and a body-frame velocity; Q1'', Q2'' = R (a_body + omega x v_body).
// The energy audit's powers are integrated along the accepted steps with the fifth-order weights
// (what an extra state would get, without steering the steps). On a rigid foundation the planar
// joint is locked: Q1..Q3 held (zero rates and accelerations), ABA on the free chain (the URDF with the planar joint fixed)
// (twin.dynamics.Dynamics, Facility.free_model).

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace nb = nanobind;

namespace {

using Vec1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Mat3 = nb::ndarray<const double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
using Out2 = nb::ndarray<nb::numpy, double, nb::ndim<2>>;
using Out1 = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using State = std::vector<double>;

// The ten sums of twin.force_elements.LinearSoil, in its field order.
struct LinearSoil {
  double nxx, nxy, nyy, nex, ney, ndx, ndy, dd, de, ee;
};

// An element set as arrays: direction n, d = p . n, e = p x n, position p, coefficient w.
struct Elements {
  std::vector<double> nx, ny, d, e, px, py, w;
};

struct Wrench {
  double fx, fy, mz;
};

template <typename A>
void expect_size(const A &a, size_t n, const char *name) {
  if (a.size() != n)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(n) +
                                " values, got " + std::to_string(a.size()));
}

LinearSoil soil_of(const Vec1 &sums, const char *name) {
  expect_size(sums, 10, name);
  const double *v = sums.data();
  return {v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9]};
}

Elements elements_of(const Mat2 &position, const Vec1 &angle, const Vec1 &coefficient,
                     const char *name) {
  const size_t n = angle.shape(0);
  if (position.shape(0) != n || position.shape(1) != 2 || coefficient.shape(0) != n)
    throw std::invalid_argument(std::string(name) + ": position (" +
                                std::to_string(position.shape(0)) + ", " +
                                std::to_string(position.shape(1)) + "), angle (" +
                                std::to_string(n) + ",), coefficient (" +
                                std::to_string(coefficient.shape(0)) +
                                ",): expected (n, 2), (n,), (n,)");
  Elements el;
  for (size_t i = 0; i < n; ++i) {
    const double nx = std::cos(angle(i)), ny = std::sin(angle(i));
    const double px = position(i, 0), py = position(i, 1);
    el.nx.push_back(nx);
    el.ny.push_back(ny);
    el.d.push_back(px * nx + py * ny);
    el.e.push_back(px * ny - py * nx);
    el.px.push_back(px);
    el.py.push_back(py);
    el.w.push_back(coefficient(i));
  }
  return el;
}

// Closed form of twin.force_elements.soil_wrench (same terms, same order).
Wrench soil_closed_form(const LinearSoil &K, const LinearSoil &C, double x, double y, double c,
                        double s, double xd, double yd, double w) {
  double fx = -(K.nxx * x + K.nxy * y + (c - 1.0) * K.ndx + s * K.nex);
  double fy = -(K.nxy * x + K.nyy * y + (c - 1.0) * K.ndy + s * K.ney);
  double mz = -(c * (K.nex * x + K.ney * y) - s * (K.ndx * x + K.ndy * y) +
                (c - 1.0) * (c * K.de - s * K.dd) + s * (c * K.ee - s * K.de));
  const double lx = c * C.nex - s * C.ndx;
  const double ly = c * C.ney - s * C.ndy;
  fx -= C.nxx * xd + C.nxy * yd + w * lx;
  fy -= C.nxy * xd + C.nyy * yd + w * ly;
  mz -= lx * xd + ly * yd + w * (c * c * C.ee - 2.0 * c * s * C.de + s * s * C.dd);
  return {fx, fy, mz};
}

// Per-element route (twin.force_elements.element_forces): each element's force -f n on its
// attachment point R p, summed; the path the nonlinear elements will take.
// With ``power``, the elements' power sum w u^2 is added to it (the dashpots' dissipation).
void add_element_forces(const Elements &el, bool rate, double x, double y, double c, double s,
                        double xd, double yd, double w, Wrench &out, double *power) {
  for (size_t i = 0; i < el.w.size(); ++i) {
    const double u = rate ? el.nx[i] * xd + el.ny[i] * yd + w * (c * el.e[i] - s * el.d[i])
                          : el.nx[i] * x + el.ny[i] * y + (c - 1.0) * el.d[i] + s * el.e[i];
    const double f = el.w[i] * u;
    if (power) *power += f * u;
    const double rx = c * el.px[i] - s * el.py[i], ry = s * el.px[i] + c * el.py[i];
    out.fx -= f * el.nx[i];
    out.fy -= f * el.ny[i];
    out.mz -= f * (rx * el.ny[i] - ry * el.nx[i]);
  }
}

// Power of the dashpots, sum c_i u_i'^2 = Q'^T C(Q3) Q' over the same sums
// (twin.force_elements.soil_dissipation).
double soil_dissipation(const LinearSoil &C, double c, double s, double xd, double yd, double w) {
  const double lx = c * C.nex - s * C.ndx;
  const double ly = c * C.ney - s * C.ndy;
  return C.nxx * xd * xd + 2.0 * C.nxy * xd * yd + C.nyy * yd * yd +
         2.0 * w * (lx * xd + ly * yd) + w * w * (c * c * C.ee - 2.0 * c * s * C.de + s * s * C.dd);
}

// A linear spring-dashpot on one joint coordinate (twin.force_elements.JointSpringDashpot).
struct JointSpring {
  std::int64_t index;
  double stiffness, damping, rest;
};

// One coefficient of a damping matrix coupling joint coordinates: tau[a] -= c q'[b]
// (twin.force_elements.JointDamping).
struct DampingEntry {
  std::int64_t a, b;
  double coefficient;
};

// A Bouc-Wen spring on one joint coordinate, its variable z an internal state
// (twin.force_elements.HystereticSpring, BoucWen).
struct Hysteretic {
  std::int64_t index;
  double stiffness, alpha, exponent, beta, gamma, amplitude;
};

// twin.drive.slide_force: the force on the table along the slide, oil column in parallel.
inline double slide_force(double command, double stroke, double stroke_rate, double k4, double d4) {
  return command - k4 * stroke - d4 * stroke_rate;
}

// twin.force_elements.bouc_wen_rate: z' = u' (A - |z|^n (gamma + beta sign(u' z))).
inline double bouc_wen_rate(const Hysteretic &h, double ud, double z) {
  const double uz = ud * z;
  const double sign = uz > 0.0 ? 1.0 : (uz < 0.0 ? -1.0 : 0.0);
  return ud * (h.amplitude - std::pow(std::abs(z), h.exponent) * (h.gamma + h.beta * sign));
}

// actuator work, soil dashpots, joint dashpots, hysteresis; the servo's hydraulic supply, valve
// throttling, leakage, oil compression, seal friction (twin.kernels.state.ENERGY_CHANNELS)
// The servo's numbers in the order of twin.servo.Servo.numbers (Kq > 0: a linear valve; tv > 0:
// a first-order valve).
struct Servo {
  double Ps, Pr, A, V0, beta, Kv, Cl, wv, zv, cv, Fc, vf, pt2, G, pc, Kq, tv;
};

// twin.servo.cavitation_factor: the bulk modulus's share below the cavitation pressure.
inline double cavitation_factor(double pressure, double pc) {
  if (pressure >= pc) return 1.0;
  return pressure > 0.0 ? pressure / pc : 0.0;
}

// The servo's rates at one state (twin.servo.servo_rates, same terms, same order).
struct ServoRates {
  double force, xd, xdd, pad, pbd;
  double supply, throttling, leakage, compression, friction;
};

// twin.servo._orifice: dp / (dp^2 + p_t^2)^(1/4).
inline double orifice(double drop, double pt2) { return drop / std::sqrt(std::sqrt(drop * drop + pt2)); }

ServoRates servo_rates(const Servo &n, double stroke, double stroke_rate, double x, double xd, double pa,
                       double pb, double command) {
  ServoRates r{};
  if (n.tv > 0.0) {  // first-order valve: its rate state stays 0
    r.xd = (command - x) / n.tv;
    r.xdd = 0.0;
  } else {
    r.xd = xd;
    r.xdd = n.wv * n.wv * (command - x) - 2.0 * n.zv * n.wv * xd;
  }
  const bool linear = n.Kq > 0.0;  // a linear valve: no stop, flows whatever the pressures
  const double opening = (linear || (-1.0 <= x && x <= 1.0)) ? x : (x > 1.0 ? 1.0 : -1.0);
  double qa, qb;
  if (linear) {
    qa = n.Kq * x;
    qb = -n.Kq * x;
  }
  if (opening >= 0.0) {
    if (!linear) {
      qa = n.Kv * opening * orifice(n.Ps - pa, n.pt2);
      qb = -n.Kv * opening * orifice(pb - n.Pr, n.pt2);
    }
    r.supply = n.Ps * qa + n.Pr * qb;
    r.throttling = (n.Ps - pa) * qa + (n.Pr - pb) * qb;
  } else {
    if (!linear) {
      qa = n.Kv * opening * orifice(pa - n.Pr, n.pt2);
      qb = -n.Kv * opening * orifice(n.Ps - pb, n.pt2);
    }
    r.supply = n.Pr * qa + n.Ps * qb;
    r.throttling = (n.Pr - pa) * qa + (n.Ps - pb) * qb;
  }
  const double ra = pa < n.Pr ? n.G * (n.Pr - pa) : (pa > n.Ps ? n.G * (n.Ps - pa) : 0.0);
  const double rb = pb < n.Pr ? n.G * (n.Pr - pb) : (pb > n.Ps ? n.G * (n.Ps - pb) : 0.0);
  r.supply += n.Pr * (ra + rb);
  r.throttling += (n.Pr - pa) * ra + (n.Pr - pb) * rb;
  const double leak = n.Cl * (pa - pb);
  const double va = n.V0 + n.A * stroke;
  const double vb = n.V0 - n.A * stroke;
  const double na = qa + ra - n.A * stroke_rate - leak;
  const double nb = qb + rb + n.A * stroke_rate + leak;
  r.pad = n.beta * cavitation_factor(pa, n.pc) / va * na;
  r.pbd = n.beta * cavitation_factor(pb, n.pc) / vb * nb;
  const double friction = n.cv * stroke_rate + n.Fc * std::tanh(stroke_rate / n.vf);
  r.force = n.A * (pa - pb) - friction;
  r.leakage = leak * (pa - pb);
  r.compression = pa * na + pb * nb;
  r.friction = friction * stroke_rate;
  return r;
}

// twin.servo.table_acceleration_x: the table point's world-horizontal acceleration.
inline double table_acceleration_x(double c, double s, double px, double py, double x_dd, double w,
                                   double w_d, double stroke_rate, double stroke_dd) {
  return x_dd + w_d * (-s * px - c * py) - w * w * (c * px - s * py) - 2.0 * w * s * stroke_rate +
         c * stroke_dd;
}

// twin.servo.controller_command: the valve command before saturation.
inline double controller_command(const std::array<double, 8> &g, const double *ref, double d, double v,
                                 double a, double dp_filtered, double error_integral) {
  return g[0] * (ref[0] - d) + g[7] * error_integral + g[1] * (ref[1] - v) + g[2] * (ref[2] - a) +
         g[3] * ref[1] + g[4] * ref[2] + g[5] * ref[3] - g[6] * dp_filtered;
}

// twin.servo.flow_compensation: the command over the orifice law's load factor (span 0: off).
inline double flow_compensation(double u, double dp, double span) {
  if (span == 0.0) return u;
  const double ratio = u > 0.0 ? 1.0 - dp / span : 1.0 + dp / span;
  return u / std::sqrt(ratio > 0.1 ? ratio : 0.1);
}

constexpr int N_ENERGY = 9;
using Powers = std::array<double, N_ENERGY>;

// The facility's model, built by Pinocchio's URDF parser from the very text the Python model
// was built from; gravity (linear, angular) (6,) as the facility sets it. ``locked``: the URDF of
// a rigid foundation's free chain (the planar joint fixed), whose joints all have one coordinate.
pinocchio::Model model_of(const std::string &urdf, Vec1 gravity, bool locked = false) {
  expect_size(gravity, 6, "gravity");
  pinocchio::Model model;
  pinocchio::urdf::buildModelFromXML(urdf, model);
  const pinocchio::JointIndex first = locked ? 1 : 2;
  if (!locked && (model.njoints < 3 || model.joints[1].nq() != 4 || model.joints[1].nv() != 3))
    throw std::invalid_argument("model: joint 1 must be the reaction mass's planar joint");
  if (locked && model.njoints < 2)
    throw std::invalid_argument("model: the free chain has no joint (the table's slide)");
  for (pinocchio::JointIndex j = first; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j)
    if (model.joints[j].nq() != 1 || model.joints[j].nv() != 1)
      throw std::invalid_argument("model: joint '" + model.names[j] +
                                  "' must have one coordinate (prismatic or revolute)");
  model.gravity = pinocchio::Motion(Eigen::Map<const pinocchio::Motion::Vector6>(gravity.data()));
  return model;
}

// Per-component absolute tolerances, each finite and > 0.
State tolerances(const Vec1 &atol) {
  State tol(atol.data(), atol.data() + atol.size());
  for (size_t i = 0; i < tol.size(); ++i)
    if (!(tol[i] > 0) || !std::isfinite(tol[i]))
      throw std::invalid_argument("atol[" + std::to_string(i) + "] = " + std::to_string(tol[i]) +
                                  ": must be finite and > 0");
  return tol;
}

// What a run returns (twin.kernels.KernelRun) at n samples of a state of m components and nv
// coordinates: owned here until `release` hands the arrays to NumPy.
struct RunOutput {
  size_t n, m, nv;
  double *states, *qdd, *mechanical, *command, *energy;
  bool released = false;
  RunOutput(size_t n_, size_t m_, size_t nv_)
      : n(n_), m(m_), nv(nv_), states(new double[n * m]), qdd(new double[n * nv]),
        mechanical(new double[n * 2]), command(new double[n]), energy(new double[n * N_ENERGY]) {}
  RunOutput(const RunOutput &) = delete;
  RunOutput &operator=(const RunOutput &) = delete;
  ~RunOutput() {
    if (released) return;
    for (double *p : {states, qdd, mechanical, command, energy}) delete[] p;
  }
  static nb::capsule owner(double *p) {
    return nb::capsule(p, [](void *q) noexcept { delete[] static_cast<double *>(q); });
  }
  nb::tuple release() {
    released = true;
    return nb::make_tuple(Out2(states, {n, m}, owner(states)), Out2(qdd, {n, nv}, owner(qdd)),
                          Out1(command, {n}, owner(command)), Out2(energy, {n, size_t(N_ENERGY)}, owner(energy)),
                          Out2(mechanical, {n, 2}, owner(mechanical)));
  }
};

class Kernel {
 public:
  Kernel(const std::string &urdf, Vec1 gravity, Vec1 spring_sums, Vec1 dashpot_sums,
         Mat2 spring_position, Vec1 spring_angle, Vec1 spring_coefficient,
         Mat2 dashpot_position, Vec1 dashpot_angle, Vec1 dashpot_coefficient,
         double oil_column_stiffness, double oil_column_damping, Mat2 joint_springs,
         Mat2 joint_damping, Mat2 hysteretic, Vec1 q_eq, double t0, double dt, Vec1 command, Mat2 pieces,
         double after_end,
         bool per_element, Vec1 servo, Vec1 controller, double stroke_zero, Vec1 table_point, double half_stroke,
         const std::string &free_urdf)
      : model_(model_of(urdf, gravity)),
        data_(model_),
        rigid_(!free_urdf.empty()),
        // a rigid foundation's free chain: the URDF with the planar joint fixed (twin's
        // locked_foundation_urdf), not buildReducedModel, whose templates triple the build time
        free_model_(free_urdf.empty() ? pinocchio::Model() : model_of(free_urdf, gravity, true)),
        free_data_(free_model_),
        nv_(model_.nv),
        K_(soil_of(spring_sums, "spring_sums")),
        C_(soil_of(dashpot_sums, "dashpot_sums")),
        springs_(elements_of(spring_position, spring_angle, spring_coefficient, "springs")),
        dashpots_(elements_of(dashpot_position, dashpot_angle, dashpot_coefficient, "dashpots")),
        k4_(oil_column_stiffness),
        d4_(oil_column_damping),
        per_element_(per_element),
        stroke_zero_(stroke_zero),
        half_stroke_(half_stroke) {
    if (joint_springs.shape(1) != 4)
      throw std::invalid_argument("joint_springs: expected rows (index, stiffness, damping, rest)");
    for (size_t i = 0; i < joint_springs.shape(0); ++i)
      joint_springs_.push_back({joint_index(joint_springs(i, 0), "joint_springs"),
                                joint_springs(i, 1), joint_springs(i, 2), joint_springs(i, 3)});
    if (joint_damping.shape(1) != 3)
      throw std::invalid_argument("joint_damping: expected rows (index, index, coefficient)");
    for (size_t i = 0; i < joint_damping.shape(0); ++i)
      joint_damping_.push_back({joint_index(joint_damping(i, 0), "joint_damping"),
                                joint_index(joint_damping(i, 1), "joint_damping"), joint_damping(i, 2)});
    if (hysteretic.shape(1) != 7)
      throw std::invalid_argument(
          "hysteretic: expected rows (index, stiffness, alpha, n, beta, gamma, A)");
    for (size_t i = 0; i < hysteretic.shape(0); ++i)
      hysteretic_.push_back({joint_index(hysteretic(i, 0), "hysteretic"), hysteretic(i, 1),
                             hysteretic(i, 2), hysteretic(i, 3), hysteretic(i, 4),
                             hysteretic(i, 5), hysteretic(i, 6)});
    ni_ = static_cast<int>(hysteretic_.size());
    has_servo_ = servo.size() > 0;
    if (has_servo_) {
      expect_size(servo, 17, "servo");
      expect_size(controller, 12, "controller");
      expect_size(table_point, 2, "table_point");
      const double *v = servo.data();
      servo_ = {v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11], v[12], v[13], v[14],
                v[15], v[16]};
      for (int i = 0; i < 8; ++i) gains_[i] = controller(i);
      alpha_ = controller(8);
      span_ = controller(9);
      period_ = controller(10);
      limit_ = controller(11);
      px_ = table_point(0);
      py_ = table_point(1);
    }
    n_ = 2 * nv_ + ni_ + (has_servo_ ? 4 : 0);
    expect_size(q_eq, nv_, "q_eq");
    q_eq_.assign(q_eq.data(), q_eq.data() + nv_);
    set_command(t0, dt, command, pieces, after_end);
    q_.setZero(model_.nq);
    v_.setZero(nv_);
    free_q_.setZero(free_model_.nq);
    free_v_.setZero(free_model_.nv);
    free_tau_.setZero(free_model_.nv);
    free_fext_.assign(free_model_.njoints, pinocchio::Force::Zero());
    tau_.setZero(nv_);
    fext_.assign(model_.njoints, pinocchio::Force::Zero());
    for (auto *stage : {&k1_, &k2_, &k3_, &k4s_, &k5_, &k6_, &k7_, &y1_, &ys_, &err_, &f1_})
      stage->assign(n_, 0.0);
    Q_.assign(nv_, 0.0);
  }

  int size() const { return n_; }
  int nv() const { return nv_; }

  // The command table: samples from t0 every dt, `after_end` after the last, and between samples
  // k, k+1 the cubic of row k of `pieces` in tau = t - t_k (twin.drive.Drive.pieces). Also between
  // runs: the estimator's streamed measured force sets each interval's end points before predicting.
  void set_command(double t0, double dt, Vec1 command, Mat2 pieces, double after_end) {
    if (!(dt > 0) || !std::isfinite(dt) || !std::isfinite(t0))
      throw std::invalid_argument("drive: t0 = " + std::to_string(t0) + ", dt = " +
                                  std::to_string(dt) + ": need finite t0 and dt > 0");
    if (command.size() < 2)
      throw std::invalid_argument("drive: command needs >= 2 samples, got " +
                                  std::to_string(command.size()));
    if (pieces.shape(0) + 1 != command.size() || pieces.shape(1) != 4)
      throw std::invalid_argument("drive: pieces must be (" + std::to_string(command.size() - 1) +
                                  ", 4), one cubic per interval");
    t0_ = t0;
    dt_ = dt;
    after_end_ = after_end;
    command_.assign(command.data(), command.data() + command.size());
    pieces_.assign(pieces.data(), pieces.data() + pieces.size());
  }

  // F_cmd(t) [N] (twin.drive.Drive.command_at). Before the first sample it holds the first value;
  // the index is computed in double and cast only once it is known to be in range (no overflow
  // for any t).
  double command_at(double t) const {
    const auto last = static_cast<std::int64_t>(command_.size()) - 1;
    const double u = (t - t0_) / dt_;
    if (!(u < static_cast<double>(last))) return t <= t0_ + last * dt_ ? command_.back() : after_end_;
    if (!(u > 0.0)) return command_.front();
    const auto k = static_cast<std::int64_t>(u);
    const double tau = t - t0_ - k * dt_, *c = &pieces_[4 * k];
    return c[0] + tau * (c[1] + tau * (c[2] + tau * c[3]));
  }

  // Q'' (nv) for absolute (Q, Q'), the command force [N] and the joint forces already in tau_
  // beyond the slide (twin.dynamics.Dynamics.accelerations); returns the soil's dashpot power.
  double accelerations(const double *Q, const double *Qd, double force, double *qdd) {
    if (rigid_) return held_accelerations(Q, Qd, force, qdd);
    set_configuration(Q, Qd);
    const double x = Q[0], y = Q[1], xd = Qd[0], yd = Qd[1], w = Qd[2];
    const double c = q_[2], s = q_[3], vx = v_[0], vy = v_[1];
    Wrench soil{0.0, 0.0, 0.0};
    double dissipation = 0.0;
    if (per_element_) {
      add_element_forces(springs_, false, x, y, c, s, xd, yd, w, soil, nullptr);
      add_element_forces(dashpots_, true, x, y, c, s, xd, yd, w, soil, &dissipation);
    } else {
      soil = soil_closed_form(K_, C_, x, y, c, s, xd, yd, w);
      dissipation = soil_dissipation(C_, c, s, xd, yd, w);
    }
    // the soil's wrench in the joint's (body) frame, about the centre of gravity
    fext_[1].linear() << c * soil.fx + s * soil.fy, c * soil.fy - s * soil.fx, 0.0;
    fext_[1].angular() << 0.0, 0.0, soil.mz;
    tau_[3] += slide_force(force, Q[3], Qd[3], k4_, d4_);
    const Eigen::Ref<const Eigen::VectorXd> q_ref(q_), v_ref(v_), tau_ref(tau_);
    const Eigen::VectorXd &a = pinocchio::aba(model_, data_, q_ref, v_ref, tau_ref, fext_);
    const double ax = a[0] - w * vy;
    const double ay = a[1] + w * vx;
    qdd[0] = c * ax - s * ay;
    qdd[1] = s * ax + c * ay;
    for (int i = 2; i < nv_; ++i) qdd[i] = a[i];
    return dissipation;
  }

  // accelerations on a rigid foundation (Dynamics._held_accelerations): ABA on the free model over
  // Q4.., Q1''..Q3'' = 0, no soil.
  double held_accelerations(const double *Q, const double *Qd, double force, double *qdd) {
    tau_[3] += slide_force(force, Q[3], Qd[3], k4_, d4_);
    for (int i = 3; i < nv_; ++i) {
      free_q_[i - 3] = Q[i];
      free_v_[i - 3] = Qd[i];
      free_tau_[i - 3] = tau_[i];
    }
    // the same overload (Ref arguments, external forces) as the soil's call: the one libpinocchio
    // instantiates, so it is not compiled again here (another overload took 100 s to build)
    const Eigen::Ref<const Eigen::VectorXd> q_ref(free_q_), v_ref(free_v_), tau_ref(free_tau_);
    const Eigen::VectorXd &a = pinocchio::aba(free_model_, free_data_, q_ref, v_ref, tau_ref, free_fext_);
    qdd[0] = qdd[1] = qdd[2] = 0.0;
    for (int i = 3; i < nv_; ++i) qdd[i] = a[i - 3];
    return 0.0;
  }

  // z' = f(t, z), the state of twin/kernels/state.py, and the energy powers [W]
  // (PythonKernel._rate).
  void rhs(double t, const State &z, State &dz, Powers &power) {
    ++evaluations_;
    const double *Qd = z.data() + nv_;
    const double *internal = z.data() + 2 * nv_;
    for (int i = 0; i < nv_; ++i) Q_[i] = q_eq_[i] + z[i];
    tau_.setZero();
    double joint_dissipation = 0.0, hysteresis = 0.0;
    for (const auto &e : joint_springs_) {
      tau_[e.index] -= e.stiffness * (Q_[e.index] - e.rest) + e.damping * Qd[e.index];
      joint_dissipation += e.damping * Qd[e.index] * Qd[e.index];
    }
    for (const auto &d : joint_damping_) {
      tau_[d.a] -= d.coefficient * Qd[d.b];
      joint_dissipation += Qd[d.a] * d.coefficient * Qd[d.b];
    }
    for (int j = 0; j < ni_; ++j) {
      const auto &h = hysteretic_[j];
      const double z_j = internal[j], ud = Qd[h.index];
      tau_[h.index] -= h.alpha * h.stiffness * Q_[h.index] + (1.0 - h.alpha) * h.stiffness * z_j;
      dz[2 * nv_ + j] = bouc_wen_rate(h, ud, z_j);
      hysteresis += (1.0 - h.alpha) * h.stiffness * z_j * ud;
    }
    double force;
    if (has_servo_) {
      const int o = 2 * nv_ + ni_;
      const ServoRates r = servo_rates(servo_, Q_[3], Qd[3], z[o], z[o + 1], z[o + 2], z[o + 3], held_);
      force = r.force;
      dz[o] = r.xd;
      dz[o + 1] = r.xdd;
      dz[o + 2] = r.pad;
      dz[o + 3] = r.pbd;
      power[4] = r.supply;
      power[5] = r.throttling;
      power[6] = r.leakage;
      power[7] = r.compression;
      power[8] = r.friction;
    } else {
      force = command_at(t);
      for (int c = 4; c < N_ENERGY; ++c) power[c] = 0.0;
    }
    const double soil = accelerations(Q_.data(), Qd, force, dz.data() + nv_);
    for (int i = 0; i < nv_; ++i) dz[i] = Qd[i];
    power[0] = slide_force(force, Q_[3], Qd[3], k4_, d4_) * Qd[3];
    power[1] = soil;
    power[2] = joint_dissipation;
    power[3] = hysteresis;
  }

  // The controller at grid time t with the state y and f(t, y) in f (twin.kernels.python's
  // `_controller`): tick k reads the stroke, its rate, the table's acceleration and the
  // high-passed pressure difference; the command of tick `apply` reaches the spool.
  void control(std::int64_t k, std::int64_t apply, const State &y, const State &f, const double *reference) {
    if (k >= 0) {
      const int o = 2 * nv_ + ni_;
      const double th = q_eq_[2] + y[2], w = y[nv_ + 2], stroke = q_eq_[3] + y[3], stroke_rate = y[nv_ + 3];
      const double a = table_acceleration_x(std::cos(th), std::sin(th), px_ + stroke, py_, f[nv_], w, f[nv_ + 2],
                                            stroke_rate, f[nv_ + 3]);
      const double dp = y[o + 2] - y[o + 3];
      filtered_ = alpha_ * (filtered_ + dp - previous_);
      previous_ = dp;
      const double *row = reference + 4 * (k - first_tick_);
      integral_ += period_ * (row[0] - (stroke - stroke_zero_));
      u_ = commands_[k - tick_base_] = flow_compensation(
          controller_command(gains_, row, stroke - stroke_zero_, stroke_rate, a, filtered_, integral_), dp, span_);
      const double middle = 0.5 * (servo_.Ps + servo_.Pr);
      peak_u_ = std::max(peak_u_, std::abs(u_));
      peak_p_ = std::max({peak_p_, std::abs(y[o + 2] - middle), std::abs(y[o + 3] - middle)});
    }
    if (apply >= 0) held_ = std::min(limit_, std::max(-limit_, commands_[apply - tick_base_]));
  }

  // Pinocchio's configuration and velocity of (Q, Q') into q_, v_ (the frames of accelerations).
  void set_configuration(const double *Q, const double *Qd) {
    const double c = std::cos(Q[2]), s = std::sin(Q[2]);
    q_[0] = Q[0];
    q_[1] = Q[1];
    q_[2] = c;
    q_[3] = s;
    for (int i = 3; i < nv_; ++i) q_[i + 1] = Q[i];
    v_[0] = c * Qd[0] + s * Qd[1];
    v_[1] = c * Qd[1] - s * Qd[0];
    for (int i = 2; i < nv_; ++i) v_[i] = Qd[i];
  }

  // Dormand-Prince 5(4) from sample to sample of t_out (as scipy's ode('dopri5').integrate
  // called at each sample): returns the states (n_times x size), Q'' (n_times x nv), the
  // command [N] (n_times,), the integrated powers [J] (n_times x 4) and the kinetic and gravity's
  // potential energy [J] (n_times x 2, Pinocchio's) at t_out (twin.kernels.KernelRun).
  nb::tuple run(Vec1 t_out, Vec1 y0, double rtol, Vec1 atol, std::int64_t max_steps) {
    const size_t n = t_out.shape(0);
    const size_t m = static_cast<size_t>(n_);
    expect_size(y0, m, "y0");
    expect_size(atol, m, "atol");
    if (n < 2) throw std::invalid_argument("t_out: need >= 2 times, got " + std::to_string(n));
    for (size_t i = 1; i < n; ++i)
      if (!(t_out(i) > t_out(i - 1)))
        throw std::invalid_argument("t_out[" + std::to_string(i) + "] = " +
                                    std::to_string(t_out(i)) + ": times must increase");
    if (!(rtol > 0 && rtol < 1)) throw std::invalid_argument("rtol: must be in (0, 1)");
    const State tol = tolerances(atol);
    evaluations_ = 0;
    steps_ = rejected_ = 0;
    RunOutput out(n, m, static_cast<size_t>(nv_));
    double *states = out.states, *qdd = out.qdd, *mechanical = out.mechanical, *command = out.command,
           *energy = out.energy;

    State y(y0.data(), y0.data() + m);
    double x = t_out(0);
    std::copy(y.begin(), y.end(), states);
    rhs(x, y, k1_, p1_);
    energy_.fill(0.0);
    std::copy(energy_.begin(), energy_.end(), energy);
    {
      nb::gil_scoped_release release;
      for (size_t i = 1; i < n; ++i) {
        dopri5_to(x, y, t_out(i), rtol, tol, max_steps);
        std::copy(y.begin(), y.end(), states + m * i);
        std::copy(energy_.begin(), energy_.end(), energy + N_ENERGY * i);
      }
      // the accelerations at the samples, evaluated afresh at (t_i, y_i) as the Python kernel
      // does; not counted as the integrator's evaluations
      const std::int64_t counted = evaluations_;
      for (size_t i = 0; i < n; ++i) command[i] = command_at(t_out(i));
      sample_energies(t_out.data(), n, states, qdd, mechanical);
      evaluations_ = counted;
    }
    return out.release();
  }

  // The closed loop (twin.kernels.python.PythonKernel.run with the servo): Dormand-Prince from
  // one time of the event grid to the next (twin.servo.event_grid: samples, ticks, delayed
  // commands), the controller at each; returns what `run` does at the output samples.
  // Ticks are numbered from `first_tick`, reference row r being tick first_tick + r. `resume`: this
  // call goes on where the last one ended (twin.fmu steps the loop one communication step a call):
  // the controller's memory (held command, high-pass, integral, peaks) and the commands of the
  // earlier ticks, which `apply` may still name, are kept.
  nb::tuple run_servo(Vec1 grid, Vec1 output, Vec1 tick, Vec1 apply, Mat2 reference, Vec1 y0, double rtol,
                      Vec1 atol, std::int64_t max_steps, bool resume, std::int64_t first_tick) {
    if (!has_servo_) throw std::invalid_argument("run_servo: the kernel has no servo");
    const size_t g_count = grid.shape(0);
    const size_t m = static_cast<size_t>(n_);
    expect_size(y0, m, "y0");
    expect_size(atol, m, "atol");
    expect_size(output, g_count, "output");
    expect_size(tick, g_count, "tick");
    expect_size(apply, g_count, "apply");
    if (reference.shape(1) != 4) throw std::invalid_argument("reference: expected rows (d_r, v_r, a_r, j_r)");
    size_t n = 0;
    for (size_t g = 0; g < g_count; ++g) n += output(g) >= 0 ? 1 : 0;
    if (g_count < 2 || n < 2) throw std::invalid_argument("grid: need >= 2 output samples");
    const State tol = tolerances(atol);
    const std::vector<double> ref(reference.data(), reference.data() + reference.size());
    const auto rows = static_cast<std::int64_t>(reference.shape(0));
    // the oldest tick whose command this call applies: the commands come in tick order, so the
    // earlier ones are spent
    std::int64_t oldest = std::numeric_limits<std::int64_t>::max();
    for (size_t g = 0; g < g_count; ++g) {
      const auto k = static_cast<std::int64_t>(tick(g)), j = static_cast<std::int64_t>(apply(g));
      if (k != -1 && !(k >= first_tick && k < first_tick + rows))
        throw std::invalid_argument("tick[" + std::to_string(g) + "] = " + std::to_string(k) +
                                    ": no reference row for it (ticks " + std::to_string(first_tick) + " to " +
                                    std::to_string(first_tick + rows - 1) + ")");
      if (j != -1 && !(j >= (resume ? tick_base_ : first_tick) && j < first_tick + rows))
        throw std::invalid_argument("apply[" + std::to_string(g) + "] = " + std::to_string(j) +
                                    ": no command of that tick is known");
      if (j != -1) oldest = std::min(oldest, j);
    }
    if (resume) {
      if (oldest != std::numeric_limits<std::int64_t>::max()) {
        commands_.erase(commands_.begin(), commands_.begin() + (oldest - tick_base_));
        tick_base_ = oldest;
      }
      if (first_tick < tick_base_)
        throw std::invalid_argument("first_tick = " + std::to_string(first_tick) + ": the ticks go on from " +
                                    std::to_string(tick_base_));
      commands_.resize(std::max(commands_.size(), static_cast<size_t>(first_tick + rows - tick_base_)), 0.0);
    } else {
      commands_.assign(static_cast<size_t>(rows), 0.0);
      tick_base_ = first_tick;
    }
    first_tick_ = first_tick;
    evaluations_ = 0;
    steps_ = rejected_ = 0;
    RunOutput out(n, m, static_cast<size_t>(nv_));
    double *states = out.states, *qdd = out.qdd, *mechanical = out.mechanical, *command = out.command,
           *energy = out.energy;
    std::vector<double> t_samples(n);
    State y(y0.data(), y0.data() + m);
    double x = grid(0);
    const int o = 2 * nv_ + ni_;
    if (!resume) {
      held_ = u_ = filtered_ = integral_ = peak_u_ = peak_p_ = 0.0;
      previous_ = y[o + 2] - y[o + 3];
    }
    energy_.fill(0.0);
    {
      nb::gil_scoped_release release;
      rhs(x, y, f1_, scratch_);  // the sensors at the start: not the integrator's evaluation
      --evaluations_;
      control(static_cast<std::int64_t>(tick(0)), static_cast<std::int64_t>(apply(0)), y, f1_, ref.data());
      rhs(x, y, k1_, p1_);
      size_t sample = 0;
      for (size_t g = 0;; ++g) {
        if (g > 0) {
          control(static_cast<std::int64_t>(tick(g)), static_cast<std::int64_t>(apply(g)), y, k1_, ref.data());
          if (apply(g) >= 0 && g + 1 < g_count) rhs(x, y, k1_, p1_);  // the spool's new command
        }
        const double stroke = q_eq_[3] + y[3];
        if (!(std::abs(stroke) < half_stroke_))
          throw std::runtime_error("the piston reached its end cap at t = " + std::to_string(grid(g)) +
                                   " s (stroke " + std::to_string(stroke) + " m, half-stroke " +
                                   std::to_string(half_stroke_) + " m)");
        if (output(g) >= 0) {
          std::copy(y.begin(), y.end(), states + m * sample);
          std::copy(energy_.begin(), energy_.end(), energy + N_ENERGY * sample);
          command[sample] = u_;
          t_samples[sample] = grid(g);
          ++sample;
        }
        if (g + 1 == g_count) break;
        dopri5_to(x, y, grid(g + 1), rtol, tol, max_steps, period_);
      }
      const std::int64_t counted = evaluations_;
      sample_energies(t_samples.data(), n, states, qdd, mechanical);
      evaluations_ = counted;
    }
    auto *peaks = new double[2]{peak_u_, peak_p_};
    nb::tuple run = out.release();
    return nb::make_tuple(run[0], run[1], run[2], run[3], run[4], Out1(peaks, {2}, RunOutput::owner(peaks)));
  }

  // Q'' at the samples, evaluated afresh at (t_i, y_i) as the Python kernel does, and the kinetic
  // and gravity's potential energy there (Pinocchio's).
  void sample_energies(const double *t, size_t n, const double *states, double *qdd, double *mechanical) {
    const size_t m = static_cast<size_t>(n_);
    State y(m);
    for (size_t i = 0; i < n; ++i) {
      std::copy(states + m * i, states + m * (i + 1), y.begin());
      rhs(t[i], y, f1_, scratch_);
      std::copy(f1_.begin() + nv_, f1_.begin() + 2 * nv_, qdd + nv_ * i);
      for (int j = 0; j < nv_; ++j) Q_[j] = q_eq_[j] + y[j];
      set_configuration(Q_.data(), y.data() + nv_);
      pinocchio::forwardKinematics(model_, data_, q_, v_);  // once, for both energies
      mechanical[2 * i] = pinocchio::computeKineticEnergy(model_, data_);
      mechanical[2 * i + 1] = pinocchio::computePotentialEnergy(model_, data_);
    }
  }

  std::int64_t evaluations() const { return evaluations_; }
  std::int64_t steps() const { return steps_; }
  std::int64_t rejected() const { return rejected_; }

  // The held valve command [-] the servo's spool follows (for single evaluations in tests).
  void set_valve_command(double command) { held_ = command; }

  // One evaluation, for tests: z' at (t, z) (the evaluation is counted).
  Out1 rhs_py(double t, Vec1 z) {
    evaluate(t, z);
    return numpy_copy(f1_.data(), n_);
  }

  // The energy powers [W] at (t, z) (ENERGY_CHANNELS), for tests.
  Out1 powers_py(double t, Vec1 z) {
    evaluate(t, z);
    return numpy_copy(scratch_.data(), N_ENERGY);
  }

  // ==== twin.estimation: batch propagation (a separate block; nothing above depends on it) ====
  // A sigma-point filter moves many states, each with its own soil, over one sample interval.
  // These two methods do that without rebuilding the model: each row of `states` is a state of
  // twin/kernels/state.py, with its own ten spring and ten dashpot sums (LinearSoil's order);
  // the kernel's own sums are put back afterwards. Closed-form soil only (not per_element).
  // Optionally each row has its own inertia of one body, `inertias` (N x 10, Pinocchio's dynamic
  // parameters m, m c, I about the joint's frame, of joint `body`): the table with a payload of
  // the row's mass (twin.estimation's payload_mass); the model's own inertia is put back afterwards.

  // Every row of `states` (N x size) from t0 to t1 with its own sums (N x 10 each), by the same
  // Dormand-Prince call as `run` makes for one sample interval. Returns (states at t1 (N x
  // size), their rates f(t1, z) (N x size), the first-same-as-last stage).
  nb::tuple propagate_batch(double t0, double t1, Mat2 states, Mat2 spring_sums, Mat2 dashpot_sums,
                            double rtol, Vec1 atol, std::int64_t max_steps, std::optional<Mat2> inertias,
                            std::int64_t body) {
    const size_t n = check_batch(states, spring_sums, dashpot_sums);
    const BodyRows rows(*this, inertias, body, n);
    const size_t m = static_cast<size_t>(n_);
    expect_size(atol, m, "atol");
    if (!(t1 > t0)) throw std::invalid_argument("propagate_batch: need t1 > t0");
    if (!(rtol > 0 && rtol < 1)) throw std::invalid_argument("rtol: must be in (0, 1)");
    State tol(atol.data(), atol.data() + m);
    auto *out = new double[n * m];
    auto *rate = new double[n * m];
    nb::capsule own_out(out, [](void *p) noexcept { delete[] static_cast<double *>(p); });
    nb::capsule own_rate(rate, [](void *p) noexcept { delete[] static_cast<double *>(p); });
    const LinearSoil K = K_, C = C_;
    const Powers energy = energy_;
    {
      nb::gil_scoped_release release;
      State y(m);
      try {
        for (size_t r = 0; r < n; ++r) {
          K_ = soil_row(spring_sums, r);
          C_ = soil_row(dashpot_sums, r);
          rows.set(r);
          for (size_t i = 0; i < m; ++i) y[i] = states(r, i);
          double x = t0;
          rhs(x, y, k1_, p1_);
          dopri5_to(x, y, t1, rtol, tol, max_steps);
          std::copy(y.begin(), y.end(), out + m * r);
          std::copy(k1_.begin(), k1_.end(), rate + m * r);
        }
      } catch (...) {
        K_ = K;
        C_ = C;
        energy_ = energy;
        throw;
      }
    }
    K_ = K;
    C_ = C;
    energy_ = energy;
    return nb::make_tuple(Out2(out, {n, m}, own_out), Out2(rate, {n, m}, own_rate));
  }

  // f(t, z) of every row of `states` (N x size) with its own sums (N x 10 each): (N x size).
  Out2 rhs_batch(double t, Mat2 states, Mat2 spring_sums, Mat2 dashpot_sums, std::optional<Mat2> inertias,
                 std::int64_t body) {
    const size_t n = check_batch(states, spring_sums, dashpot_sums);
    const BodyRows rows(*this, inertias, body, n);
    const size_t m = static_cast<size_t>(n_);
    auto *rate = new double[n * m];
    nb::capsule own_rate(rate, [](void *p) noexcept { delete[] static_cast<double *>(p); });
    const LinearSoil K = K_, C = C_;
    State y(m);
    for (size_t r = 0; r < n; ++r) {
      K_ = soil_row(spring_sums, r);
      C_ = soil_row(dashpot_sums, r);
      rows.set(r);
      for (size_t i = 0; i < m; ++i) y[i] = states(r, i);
      rhs(t, y, f1_, scratch_);
      std::copy(f1_.begin(), f1_.end(), rate + m * r);
    }
    K_ = K;
    C_ = C;
    return Out2(rate, {n, m}, own_rate);
  }

 private:
  size_t check_batch(const Mat2 &states, const Mat2 &spring_sums, const Mat2 &dashpot_sums) const {
    if (per_element_) throw std::invalid_argument("batch propagation needs the closed-form soil (per_element=False)");
    if (has_servo_) throw std::invalid_argument("batch propagation: not with the servo drive");
    const size_t n = states.shape(0);
    if (states.shape(1) != static_cast<size_t>(n_))
      throw std::invalid_argument("states: expected " + std::to_string(n_) + " columns, got " +
                                  std::to_string(states.shape(1)));
    if (spring_sums.shape(0) != n || spring_sums.shape(1) != 10 || dashpot_sums.shape(0) != n ||
        dashpot_sums.shape(1) != 10)
      throw std::invalid_argument("spring_sums, dashpot_sums: expected (" + std::to_string(n) + ", 10) each");
    return n;
  }

  // The rows' own inertia of one body (none: the model's), the model's put back on destruction
  // (also when the integration throws). On a rigid foundation the body is the free chain's, whose
  // joints are the model's less the locked planar joint (joint `body` is the free chain's body - 1),
  // each body's inertia in the same joint frame.
  class BodyRows {
   public:
    BodyRows(Kernel &k, const std::optional<Mat2> &inertias, std::int64_t body, size_t n)
        : target_(k.rigid_ ? k.free_model_ : k.model_), rows_(inertias) {
      if (!rows_) return;
      if (rows_->shape(0) != n || rows_->shape(1) != 10)
        throw std::invalid_argument("inertias: expected (" + std::to_string(n) + ", 10) (Pinocchio's dynamic parameters)");
      if (body < (k.rigid_ ? 2 : 1) || body >= static_cast<std::int64_t>(k.model_.njoints))
        throw std::invalid_argument("body: joint " + std::to_string(body) + " is not a moving joint of the model");
      body_ = static_cast<pinocchio::JointIndex>(k.rigid_ ? body - 1 : body);
      if (body_ >= static_cast<pinocchio::JointIndex>(target_.njoints) ||
          target_.names[body_] != k.model_.names[static_cast<pinocchio::JointIndex>(body)])
        throw std::invalid_argument("body: joint " + std::to_string(body) + " is not the free chain's joint " +
                                    std::to_string(body_));
      saved_ = target_.inertias[body_];
    }
    BodyRows(const BodyRows &) = delete;
    BodyRows &operator=(const BodyRows &) = delete;
    ~BodyRows() {
      if (rows_) target_.inertias[body_] = saved_;
    }
    void set(size_t r) const {
      if (!rows_) return;
      Eigen::Matrix<double, 10, 1> v;
      for (int i = 0; i < 10; ++i) v[i] = (*rows_)(r, i);
      target_.inertias[body_] = pinocchio::Inertia::FromDynamicParameters(v);
    }

   private:
    pinocchio::Model &target_;  // the model whose body the rows set: the free chain's on a rigid foundation
    const std::optional<Mat2> &rows_;
    pinocchio::JointIndex body_ = 0;
    pinocchio::Inertia saved_;
  };

  static LinearSoil soil_row(const Mat2 &sums, size_t r) {
    return {sums(r, 0), sums(r, 1), sums(r, 2), sums(r, 3), sums(r, 4),
            sums(r, 5), sums(r, 6), sums(r, 7), sums(r, 8), sums(r, 9)};
  }
  // ==== end of the batch propagation block ====

  // rhs at (t, z) into f1_ and scratch_.
  void evaluate(double t, Vec1 z) {
    expect_size(z, n_, "z");
    State y(z.data(), z.data() + n_);
    rhs(t, y, f1_, scratch_);
  }

  static Out1 numpy_copy(const double *values, size_t n) {
    auto *out = new double[n];
    std::copy(values, values + n, out);
    nb::capsule own(out, [](void *p) noexcept { delete[] static_cast<double *>(p); });
    return Out1(out, {n}, own);
  }

  std::int64_t joint_index(double value, const char *name) const {
    const auto index = static_cast<std::int64_t>(value);
    if (!(value == static_cast<double>(index)) || index < 3 || index >= nv_)
      throw std::invalid_argument(std::string(name) + ": velocity index " + std::to_string(value) +
                                  " is not a one-coordinate joint's (3 .. " +
                                  std::to_string(nv_ - 1) + ")");
    return index;
  }

  // Hairer's norm: sqrt(mean((e_i / (atol_i + rtol max(|y_i|, |y1_i|)))^2)).
  double error_norm(const State &e, const State &y, const State &y1, double rtol,
                    const State &atol) const {
    double sum = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double sk = atol[i] + rtol * std::max(std::abs(y[i]), std::abs(y1[i]));
      sum += (e[i] / sk) * (e[i] / sk);
    }
    return std::sqrt(sum / n_);
  }

  // Hairer's initial step guess (HINIT, order 5); f0 = f(x, y).
  double initial_step(double x, const State &y, const State &f0, double hmax, double rtol,
                      const State &atol) {
    double dnf = 0.0, dny = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double sk = atol[i] + rtol * std::abs(y[i]);
      dnf += (f0[i] / sk) * (f0[i] / sk);
      dny += (y[i] / sk) * (y[i] / sk);
    }
    double h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : std::sqrt(dny / dnf) * 0.01;
    h = std::min(h, hmax);
    for (int i = 0; i < n_; ++i) y1_[i] = y[i] + h * f0[i];
    rhs(x + h, y1_, f1_, scratch_);
    double der2 = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double sk = atol[i] + rtol * std::abs(y[i]);
      der2 += ((f1_[i] - f0[i]) / sk) * ((f1_[i] - f0[i]) / sk);
    }
    der2 = std::sqrt(der2) / h;
    const double der12 = std::max(std::abs(der2), std::sqrt(dnf));
    const double h1 = der12 <= 1e-15 ? std::max(1e-6, h * 1e-3) : std::pow(0.01 / der12, 0.2);
    return std::min({100.0 * h, h1, hmax});
  }

  // Integrate (x, y) to x_end, as one call of scipy's dopri5 does: the interval starts afresh
  // (Hairer's initial step guess, no step-size history), so the history is that of
  // `ode('dopri5').integrate` called at each sample. k1_ = f(x, y) on entry and on exit (first
  // same as last: the re-evaluation scipy makes at a call's start gives the same bits).
  void dopri5_to(double &x, State &y, double x_end, double rtol, const State &atol,
                 std::int64_t max_steps, double first_step = 0.0) {
    // Dormand & Prince (1980) coefficients; error weights E = b5 - b4.
    constexpr double c2 = 0.2, c3 = 0.3, c4 = 0.8, c5 = 8.0 / 9.0;
    constexpr double a21 = 0.2, a31 = 3.0 / 40.0, a32 = 9.0 / 40.0;
    constexpr double a41 = 44.0 / 45.0, a42 = -56.0 / 15.0, a43 = 32.0 / 9.0;
    constexpr double a51 = 19372.0 / 6561.0, a52 = -25360.0 / 2187.0, a53 = 64448.0 / 6561.0,
                     a54 = -212.0 / 729.0;
    constexpr double a61 = 9017.0 / 3168.0, a62 = -355.0 / 33.0, a63 = 46732.0 / 5247.0,
                     a64 = 49.0 / 176.0, a65 = -5103.0 / 18656.0;
    constexpr double a71 = 35.0 / 384.0, a73 = 500.0 / 1113.0, a74 = 125.0 / 192.0,
                     a75 = -2187.0 / 6784.0, a76 = 11.0 / 84.0;
    constexpr double e1 = 71.0 / 57600.0, e3 = -71.0 / 16695.0, e4 = 71.0 / 1920.0,
                     e5 = -17253.0 / 339200.0, e6 = 22.0 / 525.0, e7 = -1.0 / 40.0;
    // scipy's defaults: safety 0.9, step ratio in [0.2, 10], Lund stabilisation beta 0.04.
    constexpr double safe = 0.9, facc1 = 1.0 / 0.2, facc2 = 1.0 / 10.0, beta = 0.04;
    constexpr double expo1 = 0.2 - beta * 0.75, uround = 2.3e-16;
    const double hmax = std::abs(x_end - x);
    // scipy's first_step: the given one (capped at the interval), else Hairer's guess
    double h = first_step > 0.0 ? std::min(first_step, hmax) : initial_step(x, y, k1_, hmax, rtol, atol);
    double facold = 1e-4;
    bool last = false, reject = false;
    State &k1 = k1_, &k2 = k2_, &k3 = k3_, &k4 = k4s_, &k5 = k5_, &k6 = k6_, &k7 = k7_;
    State &y1 = y1_, &ys = ys_, &err = err_;
    for (std::int64_t step = 0;; ++step) {
      if (step >= max_steps)
        throw std::runtime_error("integration failed at t = " + std::to_string(x) +
                                 " s: more than " + std::to_string(max_steps) +
                                 " steps in one sample interval");
      if (0.1 * std::abs(h) <= std::abs(x) * uround)
        throw std::runtime_error("integration failed at t = " + std::to_string(x) +
                                 " s: step size too small (h = " + std::to_string(h) + ")");
      if (x + 1.01 * h - x_end > 0.0) {
        h = x_end - x;
        last = true;
      }
      ++steps_;
      for (int i = 0; i < n_; ++i) y1[i] = y[i] + h * a21 * k1[i];
      rhs(x + c2 * h, y1, k2, p2_);
      for (int i = 0; i < n_; ++i) y1[i] = y[i] + h * (a31 * k1[i] + a32 * k2[i]);
      rhs(x + c3 * h, y1, k3, p3_);
      for (int i = 0; i < n_; ++i) y1[i] = y[i] + h * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
      rhs(x + c4 * h, y1, k4, p4_);
      for (int i = 0; i < n_; ++i)
        y1[i] = y[i] + h * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
      rhs(x + c5 * h, y1, k5, p5_);
      for (int i = 0; i < n_; ++i)
        ys[i] = y[i] + h * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
      const double xph = x + h;
      rhs(xph, ys, k6, p6_);
      for (int i = 0; i < n_; ++i)
        y1[i] = y[i] + h * (a71 * k1[i] + a73 * k3[i] + a74 * k4[i] + a75 * k5[i] + a76 * k6[i]);
      rhs(xph, y1, k7, p7_);
      for (int i = 0; i < n_; ++i)
        err[i] = (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]) * h;
      const double e = error_norm(err, y, y1, rtol, atol);
      if (!std::isfinite(e))
        throw std::runtime_error("integration failed at t = " + std::to_string(x) +
                                 " s: the state is not finite");
      const double fac11 = std::pow(e, expo1);
      const double fac = std::max(facc2, std::min(facc1, fac11 / std::pow(facold, beta) / safe));
      double hnew = h / fac;
      if (e <= 1.0) {
        facold = std::max(e, 1e-4);
        // the powers along the accepted step, with the weights of the fifth-order solution; the
        // step as the times' difference, as SciPy's step callback sees it
        const double dx = xph - x;
        for (int c = 0; c < N_ENERGY; ++c)
          energy_[c] += dx * (a71 * p1_[c] + a73 * p3_[c] + a74 * p4_[c] + a75 * p5_[c] + a76 * p6_[c]);
        p1_ = p7_;
        std::swap(k1, k7);
        std::swap(y, y1);
        x = xph;
        if (last) return;
        if (std::abs(hnew) > hmax) hnew = hmax;
        if (reject) hnew = std::min(std::abs(hnew), std::abs(h));
        reject = false;
      } else {
        hnew = h / std::min(facc1, fac11 / safe);
        reject = true;
        ++rejected_;
        last = false;
      }
      h = hnew;
    }
  }

  pinocchio::Model model_;
  pinocchio::Data data_;
  bool rigid_;
  pinocchio::Model free_model_;  // a rigid foundation's: the chain above the locked planar joint
  pinocchio::Data free_data_;
  Eigen::VectorXd free_q_, free_v_, free_tau_;
  std::vector<pinocchio::Force> free_fext_;  // zero: no force on the free chain
  int nv_, ni_ = 0, n_ = 0;
  LinearSoil K_, C_;
  Elements springs_, dashpots_;
  double k4_, d4_, t0_ = 0.0, dt_ = 1.0, after_end_ = 0.0;  // the command table: set_command
  bool per_element_;
  double stroke_zero_, half_stroke_;
  bool has_servo_ = false;
  Servo servo_{};
  std::array<double, 8> gains_{};
  double alpha_ = 0.0, span_ = 0.0, period_ = 0.0, limit_ = 1.0, px_ = 0.0, py_ = 0.0;
  double held_ = 0.0, u_ = 0.0, filtered_ = 0.0, previous_ = 0.0, integral_ = 0.0;  // the controller's work data
  double peak_u_ = 0.0, peak_p_ = 0.0;  // |u| and the pressures' excursion over every tick
  std::vector<double> commands_;  // the commands of the ticks from tick_base_ on
  std::int64_t tick_base_ = 0, first_tick_ = 0;  // commands_[0]'s tick, the reference's first row's
  std::vector<JointSpring> joint_springs_;
  std::vector<DampingEntry> joint_damping_;
  std::vector<Hysteretic> hysteretic_;
  std::vector<double> q_eq_, Q_, command_, pieces_;
  State k1_, k2_, k3_, k4s_, k5_, k6_, k7_, y1_, ys_, err_, f1_;
  Powers p1_{}, p2_{}, p3_{}, p4_{}, p5_{}, p6_{}, p7_{}, scratch_{}, energy_{};
  Eigen::VectorXd q_, v_, tau_;
  std::vector<pinocchio::Force> fext_;
  std::int64_t evaluations_ = 0, steps_ = 0, rejected_ = 0;
};

}  // namespace

NB_MODULE(twin_kernel, m) {
  m.doc() = "The twin's compiled kernel: Pinocchio's ABA, the force elements, the drive and Dormand-Prince 5(4).";
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;
  m.attr("n_energy") = N_ENERGY;
  nb::class_<Kernel>(m, "Kernel")
      .def(nb::init<const std::string &, Vec1, Vec1, Vec1, Mat2, Vec1, Vec1, Mat2, Vec1, Vec1,
                    double, double, Mat2, Mat2, Mat2, Vec1, double, double, Vec1, Mat2, double, bool, Vec1, Vec1,
                    double, Vec1, double, const std::string &>(),
           nb::arg("urdf"), nb::arg("gravity"), nb::arg("spring_sums"), nb::arg("dashpot_sums"),
           nb::arg("spring_position"), nb::arg("spring_angle"), nb::arg("spring_coefficient"),
           nb::arg("dashpot_position"), nb::arg("dashpot_angle"), nb::arg("dashpot_coefficient"),
           nb::arg("oil_column_stiffness"), nb::arg("oil_column_damping"),
           nb::arg("joint_springs"), nb::arg("joint_damping"), nb::arg("hysteretic"), nb::arg("q_eq"), nb::arg("t0"),
           nb::arg("dt"), nb::arg("command"), nb::arg("pieces"), nb::arg("after_end"), nb::arg("per_element"),
           nb::arg("servo"),
           nb::arg("controller"), nb::arg("stroke_zero"), nb::arg("table_point"), nb::arg("half_stroke"),
           nb::arg("free_urdf") = "")
      .def("run", &Kernel::run, nb::arg("t_out"), nb::arg("y0"), nb::arg("rtol"), nb::arg("atol"),
           nb::arg("max_steps"))
      .def("run_servo", &Kernel::run_servo, nb::arg("grid"), nb::arg("output"), nb::arg("tick"),
           nb::arg("apply"), nb::arg("reference"), nb::arg("y0"), nb::arg("rtol"), nb::arg("atol"),
           nb::arg("max_steps"), nb::arg("resume") = false, nb::arg("first_tick") = 0)
      .def("rhs", &Kernel::rhs_py, nb::arg("t"), nb::arg("z"))
      .def("set_valve_command", &Kernel::set_valve_command, nb::arg("command"))
      .def("powers", &Kernel::powers_py, nb::arg("t"), nb::arg("z"))
      .def("command_at", &Kernel::command_at, nb::arg("t"))
      .def("set_command", &Kernel::set_command, nb::arg("t0"), nb::arg("dt"), nb::arg("command"),
           nb::arg("pieces"), nb::arg("after_end"))
      // twin.estimation's batch propagation (the separate block of Kernel)
      .def("propagate_batch", &Kernel::propagate_batch, nb::arg("t0"), nb::arg("t1"), nb::arg("states"),
           nb::arg("spring_sums"), nb::arg("dashpot_sums"), nb::arg("rtol"), nb::arg("atol"), nb::arg("max_steps"),
           nb::arg("inertias") = nb::none(), nb::arg("body") = 2)
      .def("rhs_batch", &Kernel::rhs_batch, nb::arg("t"), nb::arg("states"), nb::arg("spring_sums"),
           nb::arg("dashpot_sums"), nb::arg("inertias") = nb::none(), nb::arg("body") = 2)
      .def_prop_ro("size", &Kernel::size)
      .def_prop_ro("nv", &Kernel::nv)
      .def_prop_ro("evaluations", &Kernel::evaluations)
      .def_prop_ro("steps", &Kernel::steps)
      .def_prop_ro("rejected", &Kernel::rejected);
}
