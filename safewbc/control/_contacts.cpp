// The compiled twin of the contact part of the controller's per-tick domain update
// (safewbc/control/controller.py `_Domain.update`, which documents it and holds the Python
// reference; tests/test_fast_paths.py holds the two to the same numbers): the contacts'
// rows of J and J̇ q̇ (eq. 3), whether a sole moved enough to rebuild the support polygon, the
// world wrench map A(q) of eq. (8) and the ZMP rows on λ (eqs. 9-10).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

// compiled into safewbc.control._kernels (`_kernels.cpp` includes this file: one translation unit)
namespace safewbc_contacts {

namespace py = pybind11;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// any numpy layout without a copy (Pinocchio hands out column-major rotations)
using MatRef = Eigen::Ref<const Eigen::MatrixXd, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using MatOut = Eigen::Ref<RowMatrix>;
using VecOut = Eigen::Ref<Eigen::VectorXd>;

class ContactKinematics {
 public:
  ContactKinematics(int n_contacts, int nv, double moved_tol)
      : nc_(n_contacts), nv_(nv), tol_(moved_tol), R_(n_contacts), p_(n_contacts), key_(6 * n_contacts) {
    if (n_contacts < 0 || nv <= 0 || !(moved_tol > 0))
      throw std::invalid_argument("ContactKinematics: n_contacts >= 0, nv > 0, moved_tol > 0");
  }

  // Writes the contacts' rows of J and drift (LOCAL frame Jacobians and spatial drifts); keeps the
  // poses; True when a sole moved by more than moved_tol (position or x axis) since the poses the
  // support polygon was last built for (always at the first call).
  bool update(const py::sequence& J, const py::sequence& drift, const py::sequence& R, const py::sequence& p,
              MatOut J_out, VecOut drift_out) {
    const int nc = nc_;
    if (static_cast<int>(py::len(J)) != nc || static_cast<int>(py::len(drift)) != nc ||
        static_cast<int>(py::len(R)) != nc || static_cast<int>(py::len(p)) != nc)
      throw std::invalid_argument("ContactKinematics: one J, drift, R and p per contact");
    if (J_out.rows() < 6 * nc || J_out.cols() != nv_ || drift_out.size() != J_out.rows())
      throw std::invalid_argument("ContactKinematics: J_out must be (>= 6 n_contacts) x nv, drift_out as long");
    bool moved = !has_key_;
    for (int k = 0; k < nc; ++k) {
      // the casters live while their views are read (a converted copy would die with its caster)
      py::detail::make_caster<MatRef> cJ, cR;
      py::detail::make_caster<VecRef> cd, cp;
      if (!cJ.load(J[k], true) || !cd.load(drift[k], true) || !cR.load(R[k], true) || !cp.load(p[k], true))
        throw std::invalid_argument("ContactKinematics: J, drift, R and p must be float arrays");
      const MatRef &Jk = py::detail::cast_op<const MatRef&>(cJ), &Rk = py::detail::cast_op<const MatRef&>(cR);
      const VecRef &dk = py::detail::cast_op<const VecRef&>(cd), &pk = py::detail::cast_op<const VecRef&>(cp);
      if (Jk.rows() != 6 || Jk.cols() != nv_ || dk.size() != 6 || Rk.rows() != 3 || Rk.cols() != 3 || pk.size() != 3)
        throw std::invalid_argument("ContactKinematics: J 6 x nv, drift 6, R 3 x 3, p 3 per contact");
      J_out.middleRows(6 * k, 6) = Jk;
      drift_out.segment(6 * k, 6) = dk;
      R_[k] = Rk;
      p_[k] = pk;
      for (int i = 0; i < 3 && !moved; ++i)
        moved = std::abs(p_[k][i] - key_[6 * k + i]) > tol_ || std::abs(R_[k](i, 0) - key_[6 * k + 3 + i]) > tol_;
    }
    if (moved) {
      for (int k = 0; k < nc; ++k) {
        key_.segment<3>(6 * k) = p_[k];
        key_.segment<3>(6 * k + 3) = R_[k].col(0);
      }
      has_key_ = true;
    }
    return moved;
  }

  // A(q) about `origin` (each contact's block [[R, 0], [[p - origin]x R, R]]) into the first 6 n_c
  // columns of wrench_map, and the ZMP rows Z A(q) into zmp_out (Z: the polygon's rows on the
  // world wrench)
  void wrench_rows(const VecRef& origin, const Eigen::Ref<const RowMatrix>& Z, MatOut wrench_map, MatOut zmp_out) {
    const int nc = nc_;
    if (origin.size() != 3 || wrench_map.rows() != 6 || wrench_map.cols() < 6 * nc || Z.cols() != 6 ||
        zmp_out.rows() != Z.rows() || zmp_out.cols() != wrench_map.cols())
      throw std::invalid_argument("ContactKinematics: origin 3, wrench_map 6 x n_lambda, Z k x 6, zmp_out k x n_lambda");
    // computed in this object's own (aligned) storage and copied out: Eigen peels the first
    // coefficients of a vectorized expression off into scalar code where it learns the
    // destination's alignment only at run time, and the two round differently, so a product
    // written straight into a numpy buffer would depend on where numpy put it
    // (tests/test_compiled_alignment.py)
    W_.setZero(6, wrench_map.cols());
    for (int k = 0; k < nc; ++k) {
      const Eigen::Vector3d t = p_[k] - origin;
      Eigen::Matrix3d tx;
      tx << 0, -t[2], t[1], t[2], 0, -t[0], -t[1], t[0], 0;
      auto B = W_.middleCols(6 * k, 6);
      B.topLeftCorner<3, 3>() = R_[k];
      B.bottomLeftCorner<3, 3>() = tx * R_[k];
      B.bottomRightCorner<3, 3>() = R_[k];
    }
    wrench_map.leftCols(6 * nc) = W_.leftCols(6 * nc);
    zmp_.noalias() = Z * W_;
    zmp_out = zmp_;
  }

 private:
  int nc_, nv_;
  double tol_;
  std::vector<Eigen::Matrix3d> R_;
  std::vector<Eigen::Vector3d> p_;
  Eigen::VectorXd key_;
  RowMatrix W_, zmp_;  // the wrench map and the ZMP rows before they are copied out
  bool has_key_ = false;
};

void bind(py::module_& m) {
  m.doc() = "Compiled contact kinematics of the controller's domain update (see safewbc/control/controller.py)";
  py::class_<ContactKinematics>(m, "ContactKinematics")
      .def(py::init<int, int, double>(), py::arg("n_contacts"), py::arg("nv"), py::arg("moved_tol"))
      .def("update", &ContactKinematics::update, py::arg("J"), py::arg("drift"), py::arg("R"), py::arg("p"),
           py::arg("J_out"), py::arg("drift_out"))
      .def("wrench_rows", &ContactKinematics::wrench_rows, py::arg("origin"), py::arg("Z"),
           py::arg("wrench_map"), py::arg("zmp_out"));
}

}  // namespace safewbc_contacts
