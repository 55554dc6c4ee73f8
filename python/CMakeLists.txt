# The Python module `bstune` (issue 36): a thin binding over the same libraries as the command
# line (bstune::bstune), no second code path. After `cmake --build build`:
#   PYTHONPATH=build/python python3 -c 'import bstune'
# The package is build/python/bstune: __init__.py (the Python side: logs from DataFrames, results
# as objects) and the compiled _bstune module beside it.
# NO_EXTRAS: no link-time optimisation (the binding is thin; LTO doubled its build time).
pybind11_add_module(bstune_python MODULE NO_EXTRAS src/module.cc src/workflows.cc src/realtime.cc
                    src/pymodel.cc)
set_target_properties(bstune_python PROPERTIES
  OUTPUT_NAME _bstune
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python/bstune)
target_compile_options(bstune_python PRIVATE ${BSTUNE_WARNINGS})
target_include_directories(bstune_python PRIVATE ${PROJECT_SOURCE_DIR}/src)
add_dependencies(bstune_python bstune_controller_fmu)  # export_fmu's controller binary
# HDF5's shared library right after bstune: it resolves bstune's HDF5 symbols before the
# static archive (not position-independent code) that bstune's own link line names.
if(BSTUNE_HDF5 AND NOT BSTUNE_HDF5_SHARED_LIBRARY)
  message(FATAL_ERROR "the Python module needs HDF5's shared library (libhdf5.so) beside "
                      "libhdf5.a; configure with -DBSTUNE_PYTHON=OFF or -DBSTUNE_HDF5=OFF")
endif()
target_link_libraries(bstune_python PRIVATE bstune ${BSTUNE_HDF5_SHARED_LIBRARY})

# The pure-Python files, copied beside the module (a configure re-runs when one changes).
file(GLOB BSTUNE_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bstune/*.py
     ${CMAKE_CURRENT_SOURCE_DIR}/bstune/*.pyi ${CMAKE_CURRENT_SOURCE_DIR}/bstune/py.typed)
foreach(f IN LISTS BSTUNE_PY_FILES)
  get_filename_component(name ${f} NAME)
  configure_file(${f} ${PROJECT_BINARY_DIR}/python/bstune/${name} COPYONLY)
endforeach()

# Where Debian's python3 finds a package under the install prefix: /usr/local/lib/python3.X/
# dist-packages, or /usr/lib/python3/dist-packages for the prefix /usr.
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(BSTUNE_PYTHON_DEFAULT_DIR "lib/python3/dist-packages")
else()
  set(BSTUNE_PYTHON_DEFAULT_DIR
      "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages")
endif()
set(BSTUNE_PYTHON_INSTALL_DIR "${BSTUNE_PYTHON_DEFAULT_DIR}"
    CACHE STRING "Where `cmake --install` puts the Python package (relative to the prefix)")
install(TARGETS bstune_python LIBRARY DESTINATION ${BSTUNE_PYTHON_INSTALL_DIR}/bstune)
install(FILES ${BSTUNE_PY_FILES} DESTINATION ${BSTUNE_PYTHON_INSTALL_DIR}/bstune)

if(BSTUNE_BUILD_TESTS)
  # pytest on the module (Release stage of scripts/test.sh): Debian's python3-pytest and
  # python3-numpy, with the bstune binary for the comparisons with the command's files.
  add_test(NAME Python.Pytest
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(Python.Pytest PROPERTIES LABELS integration TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;BSTUNE_CLI=$<TARGET_FILE:bstune_cli>;PYTHONDONTWRITEBYTECODE=1;BSTUNE_TEST_FMU_DIR=${PROJECT_BINARY_DIR}/tests/fmu")
endif()
