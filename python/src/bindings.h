// What the module's files share: their registration functions and the error a log raises.
#pragma once

#include <pybind11/pybind11.h>

#include <stdexcept>
#include <string>

namespace bstune::python {

/// A log that cannot be read: raised in Python as bstune.DataError (a ConfigError).
class DataErrorOf : public std::runtime_error {
 public:
  explicit DataErrorOf(const std::string& message) : std::runtime_error(message) {}
};

void RegisterWorkflows(pybind11::module_& m);
void RegisterRealtime(pybind11::module_& m);
void RegisterPythonModels(pybind11::module_& m);

}  // namespace bstune::python
