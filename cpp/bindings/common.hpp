#pragma once
// Included first by every binding file.

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <sstream>
#include <string>

namespace py = pybind11;

namespace pi_robust::bindings {

void bind_signals(py::module_& m);
void bind_pi_observer(py::module_& m);
void bind_three_mass_chain(py::module_& m);
void bind_fdi(py::module_& m);

/// Checks the length of a vector argument coming from Python and names it in the error.
template <class V>
V sized(const Eigen::Ref<const Eigen::VectorXd>& in, const char* name) {
  if (in.size() != V::RowsAtCompileTime) {
    std::ostringstream os;
    os << name << " must have " << V::RowsAtCompileTime << " entries, got " << in.size();
    throw py::value_error(os.str());
  }
  return V(in);
}

template <class M>
M sized_matrix(const Eigen::Ref<const Eigen::MatrixXd>& in, const char* name) {
  if (in.rows() != M::RowsAtCompileTime || in.cols() != M::ColsAtCompileTime) {
    std::ostringstream os;
    os << name << " must have shape (" << M::RowsAtCompileTime << ", " << M::ColsAtCompileTime << "), got ("
       << in.rows() << ", " << in.cols() << ")";
    throw py::value_error(os.str());
  }
  return M(in);
}

}  // namespace pi_robust::bindings
