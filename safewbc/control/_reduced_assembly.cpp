// The compiled twin of the per-tick assembly of `ReducedInverseDynamicsQP` (safewbc/control/qp.py):
// the QP matrices of eq. (16) with u = M_a q̈ + h_a - J_aᵀ λ substituted, written in place into
// the buffers the solver reads. qp.py documents the formulation and holds the Python reference
// (`ReducedInverseDynamicsQP._assemble_python`); tests/test_reduced_assembly.py holds the two to
// the same matrices.
//
// Variables ξ = [q̈ (nv), λ (nλ), slacks]. Written each tick:
//   C's torque rows  D = [M_a, -J_aᵀ, 0]               l, u = ∓τ_max - h_a
//   H = S̃ᵀ S̃ + diag(Γ + selection weights)              g = S̃ᵀ ẽ + selection gradients
//       S̃ = [√Γ_u D; √w_k [J_k, 0]],  ẽ = [√Γ_u h_a; √w_k (J̇_k q̇ - y*_k)]
//   A = [M_p, -J_pᵀ, 0; J, 0, 0]                        b = [-h_p; -J̇ q̇]   (13) unactuated, (14)
//   C's wrench rows on λ (upper bounds), its barrier rows on q̈ (lower bounds, eq. 30)
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

// compiled into safewbc.control._kernels (`_kernels.cpp` includes this file: one translation unit)
namespace safewbc_reduced_assembly {

namespace py = pybind11;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatRef = Eigen::Ref<const RowMatrix>;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using IndexVec = std::vector<int>;

class ReducedAssembly {
 public:
  ReducedAssembly(int nv, int n_lambda, int n, IndexVec act, IndexVec pas, double gamma_u,
                  const VecRef& base_diagonal, int n_lambda_rows, int n_qdd_rows)
      : nv_(nv), nl_(n_lambda), n_(n), act_(std::move(act)), pas_(std::move(pas)),
        root_gamma_u_(std::sqrt(gamma_u)), base_diagonal_(base_diagonal), n_lrows_(n_lambda_rows),
        n_qrows_(n_qdd_rows) {
    nu_ = static_cast<int>(act_.size());
    if (nv <= 0 || n_lambda < 0 || n < nv + n_lambda || !(gamma_u >= 0) || n_lambda_rows < 0 ||
        n_qdd_rows < 0 || base_diagonal.size() != n || nu_ + static_cast<int>(pas_.size()) != nv)
      throw std::invalid_argument("ReducedAssembly: inconsistent sizes");
    for (int i : act_)
      if (i < 0 || i >= nv) throw std::invalid_argument("ReducedAssembly: actuated index out of range");
    for (int i : pas_)
      if (i < 0 || i >= nv) throw std::invalid_argument("ReducedAssembly: passive index out of range");
  }

  // Writes H, g, A, b and the rows of C, l, u named in the file comment; returns h_a. `terms`: the
  // task terms (`TaskTerm` tuples (J, indices, drift, target, weight)): dense rows J on q̈, or,
  // with J None, single coordinates of q̈ (`indices`).
  Eigen::VectorXd assemble(const MatRef& M, const VecRef& h, const MatRef& J, const VecRef& drift,
                           const py::list& terms, const MatRef& lambda_rows, const VecRef& lambda_bounds,
                           const MatRef& qdd_rows, const VecRef& qdd_lower, const VecRef& torque_limit) {
    if (!bound_) throw std::logic_error("ReducedAssembly: bind the solver's buffers first");
    const int nv = nv_, nl = nl_, nu = nu_, np = static_cast<int>(pas_.size()), n = n_;
    Eigen::Map<RowMatrix> H(H_.mutable_data(), n, n), A(A_.mutable_data(), np + nl, n);
    Eigen::Map<RowMatrix> C(C_.mutable_data(), C_.shape(0), n);
    Eigen::Map<Eigen::VectorXd> g(g_.mutable_data(), n), b(b_.mutable_data(), np + nl);
    Eigen::Map<Eigen::VectorXd> l(l_.mutable_data(), C_.shape(0)), u(u_.mutable_data(), C_.shape(0));
    shape(M, nv, nv, "M");
    size(h.size(), nv, "h");
    shape(J, nl, nv, "J");
    size(drift.size(), nl, "drift");
    shape(lambda_rows, n_lrows_, nl, "lambda_rows");
    size(lambda_bounds.size(), n_lrows_, "lambda_bounds");
    shape(qdd_rows, n_qrows_, nv, "qdd_rows");
    size(qdd_lower.size(), n_qrows_, "qdd_lower");
    size(torque_limit.size(), nu, "torque_limit");
    // the terms as arrays (no copy for float64 C-ordered ones), kept alive for this call
    dense_.clear();
    selection_.clear();
    int n_rows = nu;
    for (const py::handle& t : terms) {
      const py::tuple term = py::reinterpret_borrow<py::tuple>(t);
      if (term.size() != 5) throw std::invalid_argument("ReducedAssembly: a task term is (J, indices, drift, target, weight)");
      Term x{array(term[2]), array(term[3]), term[4].cast<double>(), {}, {}};
      const Eigen::Index k = x.drift.size();
      if (x.target.size() != k) throw std::invalid_argument("ReducedAssembly: task drift and target differ in size");
      if (term[0].is_none()) {
        x.indices = Indices::ensure(term[1]);
        if (!x.indices || x.indices.ndim() != 1 || x.indices.size() != k)
          throw std::invalid_argument("ReducedAssembly: a selection term's indices and target differ in size");
        const std::int64_t* idx = x.indices.data();
        for (Eigen::Index j = 0; j < k; ++j)
          if (idx[j] < 0 || idx[j] >= nv)
            throw std::invalid_argument("ReducedAssembly: selection index out of range");
        selection_.push_back(std::move(x));
      } else {
        x.J = array(term[0]);
        if (x.J.ndim() != 2 || x.J.shape(0) != k || x.J.shape(1) != nv)
          throw std::invalid_argument("ReducedAssembly: a task Jacobian of the wrong shape");
        n_rows += static_cast<int>(k);
        dense_.push_back(std::move(x));
      }
    }
    // torque rows of C: D = [M_a, -J_aᵀ] (slack columns stay zero), and h_a
    const int r_tau = n_lrows_;
    Eigen::VectorXd h_a(nu);
    for (int k = 0; k < nu; ++k) {
      const int i = act_[k];
      C.block(r_tau + k, 0, 1, nv) = M.row(i);
      C.block(r_tau + k, nv, 1, nl) = -J.col(i).transpose();
      h_a[k] = h[i];
    }
    // the least-squares cost: S̃ and ẽ stacked, H = S̃ᵀ S̃, g = S̃ᵀ ẽ
    S_.setZero(n_rows, n);
    e_.resize(n_rows);
    S_.topRows(nu) = root_gamma_u_ * C.block(r_tau, 0, nu, n);
    e_.head(nu) = root_gamma_u_ * h_a;
    int r = nu;
    for (const Term& t : dense_) {
      const int k = static_cast<int>(t.drift.size());
      const double w = std::sqrt(t.weight);
      S_.block(r, 0, k, nv) = w * Eigen::Map<const RowMatrix>(t.J.data(), k, nv);
      e_.segment(r, k) = w * (vec(t.drift) - vec(t.target));
      r += k;
    }
    H.setZero();
    H.template selfadjointView<Eigen::Lower>().rankUpdate(S_.transpose());  // S̃ᵀ S̃, lower half
    H.template triangularView<Eigen::StrictlyUpper>() = H.transpose();
    g.noalias() = S_.transpose() * e_;
    H.diagonal() += base_diagonal_;
    for (const Term& t : selection_) {
      const double* d = t.drift.data();
      const double* y = t.target.data();
      const std::int64_t* idx = t.indices.data();
      for (Eigen::Index k = 0; k < t.indices.size(); ++k) {
        const auto i = idx[k];
        H(i, i) += t.weight;
        g[i] += t.weight * (d[k] - y[k]);
      }
    }
    // equalities: unactuated rows of (13), then (14)
    for (int k = 0; k < np; ++k) {
      const int i = pas_[k];
      A.block(k, 0, 1, nv) = M.row(i);
      A.block(k, nv, 1, nl) = -J.col(i).transpose();
      b[k] = -h[i];
    }
    A.block(np, 0, nl, nv) = J;
    b.segment(np, nl) = -drift;
    // inequalities: wrench rows on λ, torque limits on D ξ + h_a, barrier rows on q̈
    C.block(0, nv, n_lrows_, nl) = lambda_rows;
    u.head(n_lrows_) = lambda_bounds;
    l.segment(r_tau, nu) = -torque_limit - h_a;
    u.segment(r_tau, nu) = torque_limit - h_a;
    const int r_bar = r_tau + nu;
    C.block(r_bar, 0, n_qrows_, nv) = qdd_rows;
    l.segment(r_bar, n_qrows_) = qdd_lower;
    return h_a;
  }

  // The solver's buffers (numpy arrays, float64, C-ordered, writeable) this object writes into;
  // held (referenced) until the next bind.
  void bind(py::array H, py::array g, py::array A, py::array b, py::array C, py::array l, py::array u) {
    const int np = static_cast<int>(pas_.size()), n = n_;
    H_ = writeable(H, n, n, "H");
    g_ = writeable(g, n, -1, "g");
    A_ = writeable(A, np + nl_, n, "A");
    b_ = writeable(b, np + nl_, -1, "b");
    const auto rows = C.ndim() == 2 ? C.shape(0) : -1;
    if (rows < n_lrows_ + nu_ + n_qrows_) throw std::invalid_argument("ReducedAssembly: C has too few rows");
    C_ = writeable(C, rows, n, "C");
    l_ = writeable(l, rows, -1, "l");
    u_ = writeable(u, rows, -1, "u");
    bound_ = true;
  }

 private:
  using Out = py::array_t<double>;
  static Out writeable(const py::array& x, py::ssize_t rows, py::ssize_t cols, const char* what) {
    const bool ok = py::isinstance<Out>(x) && (x.flags() & py::array::c_style) && x.writeable() &&
                    (cols < 0 ? x.ndim() == 1 && x.shape(0) == rows
                              : x.ndim() == 2 && x.shape(0) == rows && x.shape(1) == cols);
    if (!ok)
      throw std::invalid_argument(std::string("ReducedAssembly: ") + what +
                                  " must be a writeable C-ordered float64 array of the QP's shape");
    return py::reinterpret_borrow<Out>(x);
  }
  using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
  using Indices = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;
  struct Term {
    Array drift, target;
    double weight;
    Array J;          // dense terms
    Indices indices;  // selection terms
  };
  static Array array(const py::handle& x) {
    Array a = Array::ensure(x);
    if (!a) throw std::invalid_argument("ReducedAssembly: a task term field is not a float array");
    return a;
  }
  static Eigen::Map<const Eigen::VectorXd> vec(const Array& a) { return {a.data(), a.size()}; }
  static void size(Eigen::Index got, Eigen::Index want, const char* what) {
    if (got != want) throw std::invalid_argument(std::string("ReducedAssembly: wrong size of ") + what);
  }
  template <class T>
  static void shape(const T& X, Eigen::Index rows, Eigen::Index cols, const char* what) {
    if (X.rows() != rows || X.cols() != cols)
      throw std::invalid_argument(std::string("ReducedAssembly: wrong shape of ") + what);
  }

  int nv_, nl_, n_, nu_ = 0;
  IndexVec act_, pas_;
  double root_gamma_u_;
  Eigen::VectorXd base_diagonal_;
  int n_lrows_, n_qrows_;
  bool bound_ = false;
  Out H_, g_, A_, b_, C_, l_, u_;
  std::vector<Term> dense_, selection_;
  RowMatrix S_;
  Eigen::VectorXd e_;
};

void bind(py::module_& m) {
  m.doc() = "Compiled assembly of the reduced inverse-dynamics QP (see safewbc/control/qp.py)";
  py::class_<ReducedAssembly>(m, "ReducedAssembly")
      .def(py::init<int, int, int, IndexVec, IndexVec, double, const VecRef&, int, int>(), py::arg("nv"),
           py::arg("n_lambda"), py::arg("n"), py::arg("act"), py::arg("pas"), py::arg("gamma_u"),
           py::arg("base_diagonal"), py::arg("n_lambda_rows"), py::arg("n_qdd_rows"))
      .def("assemble", &ReducedAssembly::assemble, py::arg("M"), py::arg("h"), py::arg("J"), py::arg("drift"),
           py::arg("terms"), py::arg("lambda_rows"), py::arg("lambda_bounds"),
           py::arg("qdd_rows"), py::arg("qdd_lower"), py::arg("torque_limit"))
      .def("bind", &ReducedAssembly::bind, py::arg("H"), py::arg("g"), py::arg("A"), py::arg("b"), py::arg("C"),
           py::arg("l"), py::arg("u"));
}

}  // namespace safewbc_reduced_assembly
