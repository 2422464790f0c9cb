// One extension module, safewbc.control._kernels, for the controller's small compiled twins: each
// file below is a translation unit's worth of code in a namespace of its own, included here so
// that pybind11's and Eigen's headers are compiled once (the editable install's build here: 52 s,
// against 85 s as five modules). Each submodule mirrors its Python reference (see the files and compiled.py).
#include "_barriers.cpp"
#include "_contacts.cpp"
#include "_joint_feedback.cpp"
#include "_reduced_assembly.cpp"
#include "_tasks.cpp"

PYBIND11_MODULE(_kernels, m) {
  m.doc() = "The controller's compiled twins (see safewbc/control/compiled.py)";
  auto reduced_assembly = m.def_submodule("reduced_assembly");
  safewbc_reduced_assembly::bind(reduced_assembly);
  auto tasks = m.def_submodule("tasks");
  safewbc_tasks::bind(tasks);
  auto barriers = m.def_submodule("barriers");
  safewbc_barriers::bind(barriers);
  auto joint_feedback = m.def_submodule("joint_feedback");
  safewbc_joint_feedback::bind(joint_feedback);
  auto contacts = m.def_submodule("contacts");
  safewbc_contacts::bind(contacts);
}
