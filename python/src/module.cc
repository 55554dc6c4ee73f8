// The compiled half of the Python module `bstune` (python/bstune/__init__.py is the other):
// bstune's errors as Python exceptions, and the workflows and real-time objects registered by
// workflows.cc and realtime.cc. Every function calls the libraries the command line calls.
#include <pybind11/pybind11.h>

#include <stdexcept>

#include "bindings.h"
#include "bstune/common.h"
#include "bstune/version.h"

namespace py = pybind11;

PYBIND11_MODULE(_bstune, m) {
  m.doc() = "bstune's compiled core; use the package `bstune`, which wraps it.";
  m.attr("__version__") = bstune::kVersion;
  // ConfigError: an invalid file, dict or option (its message names the file or the dict's path
  // and the field), a ValueError; DataError: a log that cannot be read, a ConfigError.
  static py::exception<bstune::ConfigError> config_error(m, "ConfigError", PyExc_ValueError);
  // A reference held for the process's life (an exception type outlives every module object).
  static PyObject* data_error = PyErr_NewExceptionWithDoc(
      "bstune._bstune.DataError", "A log that cannot be read (its file, line and column).",
      config_error.ptr(), nullptr);
  if (data_error == nullptr) throw py::error_already_set();
  m.attr("DataError") = py::handle(data_error);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const bstune::python::DataErrorOf& e) {
      PyErr_SetString(data_error, e.what());
    } catch (const bstune::ConfigError& e) {
      PyErr_SetString(config_error.ptr(), e.what());
    }
  });
  bstune::python::RegisterWorkflows(m);
  bstune::python::RegisterRealtime(m);
  bstune::python::RegisterPythonModels(m);
  // The Python plants registered are released while the interpreter still runs.
  py::module_::import("atexit").attr("register")(m.attr("_unregister_models"));
}
