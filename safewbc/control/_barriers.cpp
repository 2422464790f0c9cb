// The compiled twin of FrameAxisBarrier.evaluate's arithmetic (safewbc/control/barriers.py, which
// documents it and holds the Python reference; tests/test_barriers.py holds the two to the same
// numbers): a frame's position along an axis of another frame (the swing clearance of paper IV-D,
// the fist height of eq. 33) or of the world, as η = [h, ḣ], F and G of ḧ = F + G q̈ (eq. 30).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <Eigen/Dense>
#include <stdexcept>
#include <string>
#include <tuple>

// compiled into safewbc.control._kernels (`_kernels.cpp` includes this file: one translation unit)
namespace safewbc_barriers {

namespace py = pybind11;
// any numpy layout without a copy (Pinocchio hands out column-major rotations)
using MatRef = Eigen::Ref<const Eigen::MatrixXd, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using Vec = Eigen::VectorXd;
using V3 = Eigen::Vector3d;
using State = std::tuple<Eigen::Vector2d, double, Vec>;  // (η, F, G)

namespace {

void check(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(std::string("frame-axis barrier: ") + what);
}

void check_frame(const MatRef& J, const VecRef& a, const VecRef& p, Eigen::Index nv, const char* which) {
  check(J.rows() == 6 && J.cols() == nv && a.size() == 6 && p.size() == 3,
        (std::string("frame ") + which + ": J must be 6 x nv, its drift 6 and its position 3 long").c_str());
}

// y = e · p_A with e the world axis
State world(const MatRef& JA, const VecRef& aA, const VecRef& pA, const VecRef& v, int axis, double sign,
            double limit) {
  check_frame(JA, aA, pA, v.size(), "A");
  check(axis >= 0 && axis < 3, "axis must be 0, 1 or 2");
  const double y = pA[axis], yd = JA.row(axis).dot(v);
  Vec G = sign * JA.row(axis).transpose();
  return {Eigen::Vector2d(sign * (y - limit), sign * yd), sign * aA[axis], std::move(G)};
}

// y = e · (p_A - p_B), e = R_B e_axis (the class docstring's G and F)
State relative(const MatRef& JA, const VecRef& aA, const VecRef& pA, const MatRef& JB, const VecRef& aB,
               const MatRef& RB, const VecRef& pB, const VecRef& v, int axis, double sign, double limit) {
  check_frame(JA, aA, pA, v.size(), "A");
  check_frame(JB, aB, pB, v.size(), "B");
  check(RB.rows() == 3 && RB.cols() == 3, "R_B must be 3 x 3");
  check(axis >= 0 && axis < 3, "axis must be 0, 1 or 2");
  const V3 e = RB.col(axis);
  const V3 d = pA - pB;
  const V3 vA = JA.topRows(3) * v;
  const V3 dd = vA - JB.topRows(3) * v;
  const V3 w = JB.bottomRows(3) * v;
  const V3 we = w.cross(e), exd = e.cross(d);
  const double y = e.dot(d), yd = e.dot(dd) + we.dot(d);
  Vec G = (JA.topRows(3) - JB.topRows(3)).transpose() * e + JB.bottomRows(3).transpose() * exd;
  const double F = e.dot(aA.head(3) - aB.head(3)) + exd.dot(aB.tail(3)) + d.dot(w.cross(we)) + 2 * we.dot(dd);
  G *= sign;
  return {Eigen::Vector2d(sign * (y - limit), sign * yd), sign * F, std::move(G)};
}

}  // namespace

void bind(py::module_& m) {
  m.doc() = "Compiled frame-axis barrier arithmetic (see safewbc/control/barriers.py)";
  m.def("frame_axis_world", &world, py::arg("JA"), py::arg("aA"), py::arg("pA"), py::arg("v"), py::arg("axis"),
        py::arg("sign"), py::arg("limit"));
  m.def("frame_axis_relative", &relative, py::arg("JA"), py::arg("aA"), py::arg("pA"), py::arg("JB"),
        py::arg("aB"), py::arg("RB"), py::arg("pB"), py::arg("v"), py::arg("axis"), py::arg("sign"),
        py::arg("limit"));
}

}  // namespace safewbc_barriers
