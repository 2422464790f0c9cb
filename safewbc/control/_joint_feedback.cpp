// The compiled twin of one swing leg's step of SwingJointFeedback.torque (safewbc/control/
// joint_feedback.py, which documents the loop and holds the Python reference;
// tests/test_joint_feedback.py holds the two to the same numbers): targets relaxed toward the
// measurement, the bounded PD correction added to the actuators' torques, the next tick's targets.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>

// compiled into safewbc.control._kernels (`_kernels.cpp` includes this file: one translation unit)
namespace safewbc_joint_feedback {

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Indices = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

namespace {

void check(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(std::string("swing joint feedback: ") + what);
}

const std::int64_t* indices(const Indices& idx, py::ssize_t k, py::ssize_t bound, const char* what) {
  check(idx.ndim() == 1 && idx.size() == k, what);
  const std::int64_t* p = idx.data();
  for (py::ssize_t j = 0; j < k; ++j) check(p[j] >= 0 && p[j] < bound, what);
  return p;
}

// (q_d, v_d) of the next tick; adds clip(kp (q_d - q) + kd (v_d - v), ±limit) to out[ui]
std::tuple<Array, Array> step(const Array& q, const Array& v, const Array& qdd, const Indices& qi, const Indices& vi,
                              const Indices& ui, const py::object& targets, const Array& kp, const Array& kd,
                              double keep_q, double keep_v, double dt, double limit, py::array_t<double> out) {
  const py::ssize_t k = qi.size();
  check(q.ndim() == 1 && v.ndim() == 1 && qdd.size() == v.size(), "q, v and qdd must be vectors (qdd as v)");
  check(kp.size() == k && kd.size() == k, "kp and kd need one entry per joint");
  check(out.ndim() == 1 && out.writeable() && (out.flags() & py::array::c_style), "out must be a writeable vector");
  const auto* iq = indices(qi, k, q.size(), "q indices out of range or of the wrong size");
  const auto* iv = indices(vi, k, v.size(), "v indices out of range or of the wrong size");
  const auto* iu = indices(ui, k, out.size(), "actuator indices out of range or of the wrong size");
  const double *qp = q.data(), *vp = v.data(), *ap = qdd.data(), *kpp = kp.data(), *kdp = kd.data();
  const double *qd_prev = nullptr, *vd_prev = nullptr;
  Array qd_old, vd_old;
  if (!targets.is_none()) {
    const auto t = targets.cast<py::tuple>();
    check(t.size() == 2, "targets must be (q_d, v_d)");
    qd_old = Array::ensure(t[0]);
    vd_old = Array::ensure(t[1]);
    check(qd_old && vd_old && qd_old.size() == k && vd_old.size() == k, "targets of the wrong size");
    qd_prev = qd_old.data();
    vd_prev = vd_old.data();
  }
  Array q_next(k), v_next(k);
  double *qn = q_next.mutable_data(), *vn = v_next.mutable_data(), *o = out.mutable_data();
  for (py::ssize_t j = 0; j < k; ++j) {
    const double q_m = qp[iq[j]], v_m = vp[iv[j]];
    const double q_d = qd_prev ? q_m + keep_q * (qd_prev[j] - q_m) : q_m;
    const double v_d = vd_prev ? v_m + keep_v * (vd_prev[j] - v_m) : v_m;
    o[iu[j]] += std::clamp(kpp[j] * (q_d - q_m) + kdp[j] * (v_d - v_m), -limit, limit);
    vn[j] = v_d + ap[iv[j]] * dt;
    qn[j] = q_d + vn[j] * dt;
  }
  return {std::move(q_next), std::move(v_next)};
}

}  // namespace

void bind(py::module_& m) {
  m.doc() = "Compiled swing-leg joint feedback step (see safewbc/control/joint_feedback.py)";
  m.def("step", &step, py::arg("q"), py::arg("v"), py::arg("qdd"), py::arg("qi"), py::arg("vi"), py::arg("ui"),
        py::arg("targets"), py::arg("kp"), py::arg("kd"), py::arg("keep_q"), py::arg("keep_v"), py::arg("dt"),
        py::arg("limit"), py::arg("out"));
}

}  // namespace safewbc_joint_feedback
