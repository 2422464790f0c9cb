// The compiled twin of FrameAxisBarrier.evaluate's arithmetic (safewbc/control/barriers.py, which
// documents it and holds the Python reference; tests/test_barriers.py holds the two to the same
// numbers): a frame's position along an axis of another frame (the swing clearance of paper IV-D,
// the fist height of eq. 33) or of the world, as η = [h, ḣ], F and G of ḧ = F + G q̈ (eq. 30).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Dense>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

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

void check_pairs(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(std::string("sphere pairs: ") + what);
}

// SphereDistanceGroup.evaluate's arithmetic: pairs of frames (a_k, b_k) from the frames' world-
// aligned Jacobians J_f (6 x nv), positions p_f and spatial drifts a_f; writes row k of η (n x 2),
// F (n) and G (n x nv):  d = p_a - p_b, n = d/|d|, D = J_a - J_b (linear rows), ḋ = D v,
// η = [|d| - clearance, n·ḋ], F = n·(a_a - a_b) + (|ḋ|² - (n·ḋ)²)/|d|, G = nᵀ D.
// Each row is computed in this function's own storage and copied out (the result must not
// depend on the output buffers' alignment, tests/test_compiled_alignment.py).
void sphere_pairs(const py::sequence& J, const py::sequence& p, const py::sequence& a,
                  const std::vector<int>& frame_a, const std::vector<int>& frame_b, const VecRef& clearance,
                  const VecRef& v, Eigen::Ref<Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>> eta,
                  Eigen::Ref<Vec> F, Eigen::Ref<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> G) {
  const auto nf = static_cast<int>(py::len(J));
  const auto n = static_cast<Eigen::Index>(frame_a.size());
  const auto nv = v.size();
  check_pairs(static_cast<int>(py::len(p)) == nf && static_cast<int>(py::len(a)) == nf, "one J, p and drift per frame");
  check_pairs(static_cast<Eigen::Index>(frame_b.size()) == n && clearance.size() == n && eta.rows() == n &&
            F.size() == n && G.rows() == n && G.cols() == nv,
        "pairs: frame_a, frame_b, clearance, eta (n x 2), F (n) and G (n x nv) must agree");
  // the frames' data, held by their casters while it is read (a converted copy dies with its caster)
  std::vector<py::detail::make_caster<MatRef>> cJ(nf);
  std::vector<py::detail::make_caster<VecRef>> cp(nf), ca(nf);
  for (int f = 0; f < nf; ++f) {
    check_pairs(cJ[f].load(J[f], true) && cp[f].load(p[f], true) && ca[f].load(a[f], true),
          "J, p and the drifts must be float arrays");
    const MatRef& Jf = py::detail::cast_op<const MatRef&>(cJ[f]);
    check_pairs(Jf.rows() == 6 && Jf.cols() == nv && py::detail::cast_op<const VecRef&>(cp[f]).size() == 3 &&
              py::detail::cast_op<const VecRef&>(ca[f]).size() == 6,
          "each frame: J 6 x nv, p 3, drift 6");
  }
  auto Jof = [&](int f) -> const MatRef& { return py::detail::cast_op<const MatRef&>(cJ[f]); };
  auto vec = [](auto& c) -> const VecRef& { return py::detail::cast_op<const VecRef&>(c); };
  Eigen::Matrix<double, 3, Eigen::Dynamic> D(3, nv);
  Eigen::RowVectorXd g(nv);
  for (Eigen::Index k = 0; k < n; ++k) {
    const int fa = frame_a[k], fb = frame_b[k];
    check_pairs(fa >= 0 && fa < nf && fb >= 0 && fb < nf, "pair frame index out of range");
    D = Jof(fa).topRows(3) - Jof(fb).topRows(3);
    const V3 d = vec(cp[fa]) - vec(cp[fb]);
    const V3 acc = vec(ca[fa]).head(3) - vec(ca[fb]).head(3);
    const double dist = d.norm();
    check_pairs(dist > 0, "two spheres of a pair have the same centre");
    const V3 nrm = d / dist;
    const V3 dd = D * v;
    const double nd = nrm.dot(dd);
    g.noalias() = nrm.transpose() * D;
    G.row(k) = g;
    eta(k, 0) = dist - clearance[k];
    eta(k, 1) = nd;
    F[k] = nrm.dot(acc) + (dd.dot(dd) - nd * nd) / dist;
  }
}

void bind(py::module_& m) {
  m.doc() = "Compiled frame-axis barrier arithmetic (see safewbc/control/barriers.py)";
  m.def("frame_axis_world", &world, py::arg("JA"), py::arg("aA"), py::arg("pA"), py::arg("v"), py::arg("axis"),
        py::arg("sign"), py::arg("limit"));
  m.def("frame_axis_relative", &relative, py::arg("JA"), py::arg("aA"), py::arg("pA"), py::arg("JB"),
        py::arg("aB"), py::arg("RB"), py::arg("pB"), py::arg("v"), py::arg("axis"), py::arg("sign"),
        py::arg("limit"));
  m.def("sphere_pairs", &sphere_pairs, py::arg("J"), py::arg("p"), py::arg("a"), py::arg("frame_a"),
        py::arg("frame_b"), py::arg("clearance"), py::arg("v"), py::arg("eta"), py::arg("F"), py::arg("G"));
}

}  // namespace safewbc_barriers
