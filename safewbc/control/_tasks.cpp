// The compiled twins of the task outputs' arithmetic (safewbc/control/tasks.py, rotations.py):
// y = y_a - y_d, ẏ, and y* = -Kp y - Kd ẏ + ÿ_d of eq. (15), in one call per task instead of a
// dozen numpy operations. tasks.py holds the Python references and documents the quantities;
// tests/test_tasks.py holds each pair to the same numbers. The model quantities (placements,
// Jacobians, drifts) still come from Pinocchio through RobotModel.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>
#include <string>
#include <tuple>

// compiled into safewbc.control._kernels (`_kernels.cpp` includes this file: one translation unit)
namespace safewbc_tasks {

namespace py = pybind11;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// any numpy layout without a copy (Pinocchio hands out column-major rotations, row-major Jacobians)
using MatRef = Eigen::Ref<const Eigen::MatrixXd, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using Mat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;

namespace {

void check(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(std::string("task output: ") + what);
}

// (y, ẏ, y*) of eq. (15) for y = actual - pos_ref, ẏ = rate - vel_ref
std::tuple<Vec, Vec, Vec> pd(const VecRef& actual, const VecRef& rate, const VecRef& pos_ref, const VecRef& vel_ref,
                             const VecRef& acc_ref, double kp, double kd) {
  const auto n = actual.size();
  check(rate.size() == n && pos_ref.size() == n && vel_ref.size() == n && acc_ref.size() == n,
        "actual, rate and the references must have one size");
  Vec y = actual - pos_ref, yd = rate - vel_ref;
  Vec target = -kp * y - kd * yd + acc_ref;
  return {std::move(y), std::move(yd), std::move(target)};
}

double wrap(double a) {  // rotations.wrap_angle_float: Python's modulo (the sign of the divisor)
  const double two_pi = 2 * M_PI;
  double r = std::fmod(a + M_PI, two_pi);
  if (r < 0) r += two_pi;
  return r - M_PI;
}

// EulerZYXTask.compute's arithmetic (rotations.euler_zyx_kinematics): returns
// (J_theta = E⁻¹ J_ω, drift = E⁻¹ (J̇_ω q̇ - Ė θ̇), y*, y, ẏ) with y = wrap(θ - θ_d)
std::tuple<RowMatrix, Vec, Vec, Vec, Vec> euler_zyx(const MatRef& R, const MatRef& J6, const VecRef& v,
                                                    const VecRef& drift6, const VecRef& pos_ref,
                                                    const VecRef& vel_ref, const VecRef& acc_ref, double kp,
                                                    double kd) {
  check(R.rows() == 3 && R.cols() == 3, "R must be 3 x 3");
  check(J6.rows() == 6 && J6.cols() == v.size(), "J must be 6 x nv");
  check(drift6.size() == 6 && pos_ref.size() == 3 && vel_ref.size() == 3 && acc_ref.size() == 3,
        "drift must have 6 entries, the references 3");
  const auto Jw = J6.bottomRows(3);
  const Eigen::Vector3d w = Jw * v;
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  const double pitch = std::atan2(-R(2, 0), std::hypot(R(2, 1), R(2, 2)));
  const double roll = std::atan2(R(2, 1), R(2, 2));
  const double cy = std::cos(yaw), sy = std::sin(yaw), cp = std::cos(pitch), sp = std::sin(pitch);
  const double tp = std::tan(pitch);
  const double e00 = cy * tp, e01 = sy * tp, e20 = cy / cp, e21 = sy / cp;
  const double yaw_dot = e00 * w[0] + e01 * w[1] + w[2], pitch_dot = -sy * w[0] + cy * w[1];
  const double roll_dot = e20 * w[0] + e21 * w[1];
  const double ax = drift6[3], ay = drift6[4], az = drift6[5];
  const double c0 = ax - (-cy * yaw_dot * pitch_dot + (-sy * yaw_dot * cp - cy * sp * pitch_dot) * roll_dot);
  const double c1 = ay - (-sy * yaw_dot * pitch_dot + (cy * yaw_dot * cp - sy * sp * pitch_dot) * roll_dot);
  const double c2 = az + cp * pitch_dot * roll_dot;
  Vec drift(3);
  drift << e00 * c0 + e01 * c1 + c2, -sy * c0 + cy * c1, e20 * c0 + e21 * c1;
  Mat3 E_inv;
  E_inv << e00, e01, 1.0, -sy, cy, 0.0, e20, e21, 0.0;
  RowMatrix J_theta = E_inv * Jw;
  const double theta[3] = {yaw, pitch, roll}, theta_dot[3] = {yaw_dot, pitch_dot, roll_dot};
  Vec y(3), yd(3), target(3);
  for (int i = 0; i < 3; ++i) {
    y[i] = wrap(theta[i] - pos_ref[i]);
    yd[i] = theta_dot[i] - vel_ref[i];
    target[i] = -kp * y[i] - kd * yd[i] + acc_ref[i];
  }
  return {std::move(J_theta), std::move(drift), std::move(target), std::move(y), std::move(yd)};
}

// log3 of a rotation matrix (as pinocchio.log3: the rotation vector, angle in [0, π])
Eigen::Vector3d log3(const Mat3& R) {
  const double tr = R.trace();
  const double c = std::min(1.0, std::max(-1.0, 0.5 * (tr - 1.0)));
  const double theta = std::acos(c);
  const Eigen::Vector3d axis(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  if (theta < 1e-4) return (0.5 + theta * theta / 12.0) * axis;  // θ / (2 sin θ) -> 1/2 + θ²/12
  if (M_PI - theta > 1e-3) return (theta / (2.0 * std::sin(theta))) * axis;
  // near π the axis comes from the symmetric part: R ≈ 2 n nᵀ - I
  Eigen::Vector3d n;
  const Eigen::Vector3d d = (R.diagonal().array() + 1.0).max(0.0).sqrt() / std::sqrt(2.0);
  int k;
  d.maxCoeff(&k);
  n = (R.col(k) + R.row(k).transpose()) / (4.0 * d[k]);
  n[k] = d[k];
  if (n.dot(axis) < 0) n = -n;
  return theta * n.normalized();
}

// FramePoseTask.compute's arithmetic: y = [p - p_d, log3(R R_dᵀ)], ẏ = J q̇ - v_d, y* (eq. 15)
std::tuple<Vec, Vec, Vec> frame_pose(const VecRef& p, const MatRef& R, const MatRef& J6, const VecRef& v,
                                     const VecRef& pos_ref, const MatRef& rot_ref, const VecRef& vel_ref,
                                     const VecRef& acc_ref, double kp, double kd) {
  check(p.size() == 3 && R.rows() == 3 && R.cols() == 3 && rot_ref.rows() == 3 && rot_ref.cols() == 3,
        "p must have 3 entries, R and the reference rotation be 3 x 3");
  check(J6.rows() == 6 && J6.cols() == v.size(), "J must be 6 x nv");
  check(pos_ref.size() == 6 && vel_ref.size() == 6 && acc_ref.size() == 6, "the references must have 6 entries");
  const Mat3 Rerr = R * rot_ref.transpose();
  Vec y(6), yd = J6 * v - vel_ref;
  y.head(3) = p - pos_ref.head(3);
  y.tail(3) = log3(Rerr);
  Vec target = -kp * y - kd * yd + acc_ref;
  return {std::move(y), std::move(yd), std::move(target)};
}

}  // namespace

void bind(py::module_& m) {
  m.doc() = "Compiled task-output arithmetic (see safewbc/control/tasks.py)";
  m.def("pd", &pd, py::arg("actual"), py::arg("rate"), py::arg("pos_ref"), py::arg("vel_ref"), py::arg("acc_ref"),
        py::arg("kp"), py::arg("kd"));
  m.def("euler_zyx", &euler_zyx, py::arg("R"), py::arg("J"), py::arg("v"), py::arg("drift"), py::arg("pos_ref"),
        py::arg("vel_ref"), py::arg("acc_ref"), py::arg("kp"), py::arg("kd"));
  m.def("frame_pose", &frame_pose, py::arg("p"), py::arg("R"), py::arg("J"), py::arg("v"), py::arg("pos_ref"),
        py::arg("rot_ref"), py::arg("vel_ref"), py::arg("acc_ref"), py::arg("kp"), py::arg("kd"));
}

}  // namespace safewbc_tasks
