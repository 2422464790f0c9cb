// The compiled twin of safewbc/control/active_set.py (`WarmActiveSet`): eq. (16) solved exactly
// on the previous tick's active set, with the QP's optimality conditions checked. The algorithm,
// its tolerances and its active-set updates are those of the Python class, which documents them
// and is the fallback where this extension is not built; tests/test_active_set.py holds the two
// to the same answers.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Dense>
#include <algorithm>
#include <optional>
#include <vector>

namespace py = pybind11;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatRef = Eigen::Ref<const RowMatrix>;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;

class WarmActiveSet {
 public:
  WarmActiveSet(int n, int n_eq, int n_in, double tol, int max_updates)
      : n_(n), n_eq_(n_eq), n_in_(n_in), tol_(tol), max_updates_(max_updates) {
    if (n <= 0 || n_eq < 0 || n_in < 0 || !(tol > 0) || max_updates < 0)
      throw std::invalid_argument("WarmActiveSet: n > 0, n_eq >= 0, n_in >= 0, tol > 0, max_updates >= 0");
  }

  void learn(const VecRef& z) {
    check_size(z.size(), n_in_, "z");
    lower_.clear();
    upper_.clear();
    for (int i = 0; i < n_in_; ++i) {
      if (z[i] < -tol_) lower_.push_back(i);
      else if (z[i] > tol_) upper_.push_back(i);
    }
    known_ = true;
  }

  std::optional<Eigen::VectorXd> solve(const MatRef& H, const VecRef& g, const MatRef& A, const VecRef& b,
                                       const MatRef& C, const VecRef& l, const VecRef& u) {
    check_shape(H, n_, n_, "H");
    check_size(g.size(), n_, "g");
    check_shape(A, n_eq_, n_, "A");
    check_size(b.size(), n_eq_, "b");
    check_shape(C, n_in_, n_, "C");
    check_size(l.size(), n_in_, "l");
    check_size(u.size(), n_in_, "u");
    if (!known_) return std::nullopt;
    h_factored_ = false;
    std::vector<int> lower = lower_, upper = upper_;
    for (int update = 0; update <= max_updates_; ++update) {
      if (!solve_on(H, g, A, b, C, l, u, lower, upper)) break;
      // the other KKT conditions: multipliers on the side of their bound, every row within bounds
      std::vector<char> drop_lo(lower.size(), 0), drop_hi(upper.size(), 0);
      bool optimal = true;
      const int nl = static_cast<int>(lower.size());
      for (int k = 0; k < nl; ++k) {
        const int i = lower[k];
        if (z_[k] > tol_ && l[i] != u[i]) drop_lo[k] = 1, optimal = false;
      }
      for (int k = 0; k < static_cast<int>(upper.size()); ++k) {
        const int i = upper[k];
        if (z_[nl + k] < -tol_ && l[i] != u[i]) drop_hi[k] = 1, optimal = false;
      }
      std::vector<int> below, above;
      for (int i = 0; i < n_in_; ++i) {
        if (Cx_[i] < l[i] - tol_) below.push_back(i), optimal = false;
        else if (Cx_[i] > u[i] + tol_) above.push_back(i), optimal = false;
      }
      if (optimal) {
        lower_ = lower;
        upper_ = upper;
        ++accepted_;
        updates_ += update;
        return x_;
      }
      lower = updated(lower, drop_lo, below);
      upper = updated(upper, drop_hi, above);
    }
    ++declined_;
    return std::nullopt;
  }

  int accepted() const { return accepted_; }
  int declined() const { return declined_; }
  int updates() const { return updates_; }
  bool known() const { return known_; }

 private:
  static void check_size(Eigen::Index got, int want, const char* what) {
    if (got != want) throw std::invalid_argument(std::string("WarmActiveSet: wrong size of ") + what);
  }
  static void check_shape(const MatRef& M, int rows, int cols, const char* what) {
    if (M.rows() != rows || M.cols() != cols)
      throw std::invalid_argument(std::string("WarmActiveSet: wrong shape of ") + what);
  }

  // W minus the dropped rows, plus the violated ones, sorted (as numpy's union1d/setdiff1d)
  static std::vector<int> updated(const std::vector<int>& W, const std::vector<char>& drop,
                                  const std::vector<int>& add) {
    std::vector<int> out;
    for (size_t k = 0; k < W.size(); ++k)
      if (!drop[k]) out.push_back(W[k]);
    out.insert(out.end(), add.begin(), add.end());
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  // The KKT solve on W = lower ∪ upper; false if singular or not accurate to tol. The Python class
  // factorizes the whole KKT matrix (LU); here H > 0 is used (the range-space method, the same
  // solution):  H = L Lᵀ,  E = [A; C_W],  V = L⁻¹ Eᵀ,  S = E H⁻¹ Eᵀ = Vᵀ V,  w = L⁻¹ g,
  //   S [y; z] = -[b; b_W] - Vᵀ w,   x = -L⁻ᵀ (w + V [y; z]).
  // L is factorized once per `solve` call (its active-set updates share H); S needs E's rows
  // linearly independent, checked on the pivots of its Cholesky factor.
  bool solve_on(const MatRef& H, const VecRef& g, const MatRef& A, const VecRef& b, const MatRef& C,
                const VecRef& l, const VecRef& u, const std::vector<int>& lower, const std::vector<int>& upper) {
    const int n = n_, ne = n_eq_;
    const int nl = static_cast<int>(lower.size()), nw = nl + static_cast<int>(upper.size());
    const int me = ne + nw;
    if (!h_factored_) {
      llt_H_.compute(H);
      if (llt_H_.info() != Eigen::Success) return false;
      w_ = llt_H_.matrixL().solve(g);
      h_factored_ = true;
    }
    E_.resize(me, n);
    rhs_.resize(me);
    E_.topRows(ne) = A;
    rhs_.head(ne) = b;
    for (int k = 0; k < nw; ++k) {
      const int i = k < nl ? lower[k] : upper[k - nl];
      E_.row(ne + k) = C.row(i);
      rhs_[ne + k] = k < nl ? l[i] : u[i];
    }
    Vt_ = E_;  // Vᵀ = (L⁻¹ Eᵀ)ᵀ
    llt_H_.matrixL().solveInPlace(Vt_.transpose());
    mult_ = -rhs_;
    mult_.noalias() -= Vt_ * w_;
    S_.resize(me, me);
    S_.noalias() = Vt_ * Vt_.transpose();
    if (me) {
      llt_S_.compute(S_);
      if (llt_S_.info() != Eigen::Success) return false;
      const double pivot = llt_S_.matrixLLT().diagonal().cwiseAbs2().minCoeff();
      if (!(pivot > 1e-12 * S_.diagonal().maxCoeff())) return false;  // dependent rows
      llt_S_.solveInPlace(mult_);
    }
    x_ = w_;
    x_.noalias() += Vt_.transpose() * mult_;
    llt_H_.matrixU().solveInPlace(x_);
    x_ = -x_;
    if (!x_.allFinite() || !mult_.allFinite()) return false;
    z_ = mult_.tail(nw);
    // the solve's accuracy: the dual, equality and active rows' residuals within the tolerance
    r_ = H * x_ + g;
    r_.noalias() += E_.transpose() * mult_;
    if (r_.cwiseAbs().maxCoeff() > tol_) return false;
    if (me) {
      rhs_.noalias() -= E_ * x_;
      if (rhs_.cwiseAbs().maxCoeff() > tol_) return false;
    }
    Cx_.noalias() = C * x_;
    return true;
  }

  int n_, n_eq_, n_in_;
  double tol_;
  int max_updates_;
  bool known_ = false;
  std::vector<int> lower_, upper_;
  int accepted_ = 0, declined_ = 0, updates_ = 0;
  bool h_factored_ = false;  // L of this `solve` call's H
  Eigen::LLT<Eigen::MatrixXd> llt_H_, llt_S_;
  Eigen::MatrixXd Vt_, E_, S_;
  Eigen::VectorXd w_, rhs_, mult_, x_, z_, r_, Cx_;
};

PYBIND11_MODULE(_active_set, m) {
  m.doc() = "Compiled WarmActiveSet (see safewbc/control/active_set.py)";
  py::class_<WarmActiveSet>(m, "WarmActiveSet")
      .def(py::init<int, int, int, double, int>(), py::arg("n"), py::arg("n_eq"), py::arg("n_in"),
           py::arg("tol"), py::arg("max_updates") = 2)
      .def("learn", &WarmActiveSet::learn, py::arg("z"))
      .def("solve", &WarmActiveSet::solve, py::arg("H"), py::arg("g"), py::arg("A"), py::arg("b"),
           py::arg("C"), py::arg("l"), py::arg("u"))
      .def_property_readonly("accepted", &WarmActiveSet::accepted)
      .def_property_readonly("declined", &WarmActiveSet::declined)
      .def_property_readonly("updates", &WarmActiveSet::updates)
      .def_property_readonly("known", &WarmActiveSet::known);
}
