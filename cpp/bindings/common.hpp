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
void bind_input_integrators(py::module_& m);

}  // namespace pi_robust::bindings
