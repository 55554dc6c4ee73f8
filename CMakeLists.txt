cmake_minimum_required(VERSION 3.25)
project(bstune VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Sliding-mode backstepping with DOB and super-twisting: identify, tune, bench, deploy")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BSTUNE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(BSTUNE_BUILD_BENCHMARKS "Build the Google Benchmark suite" ON)
option(BSTUNE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(BSTUNE_FUZZ "Build the libFuzzer targets of the parsers (clang; with BSTUNE_SANITIZE)" OFF)
# Unity build of the libraries and the command line: their sources compiled 8 to a translation
# unit, so that Eigen's, Ceres's and nlohmann-json's headers and templates are compiled once per
# batch instead of once per file (a build from scratch: ~40 % less compile time). A source with
# its own compile options or definitions is compiled alone (CMake leaves it out of the batches).
# Off for the edit loop, where a changed file then recompiles alone.
option(BSTUNE_UNITY_BUILD "Compile the library sources in batches (faster builds from scratch)" ON)
set(BSTUNE_UNITY_BATCH_SIZE 8 CACHE STRING "Sources per batch of the unity build (0: one batch)")
# MPI (bench, tune and pipeline over the ranks of mpirun / srun): on when Open MPI or MPICH is
# found. Without it everything builds and runs in one process, as with it when started alone.
set(MPI_CXX_SKIP_MPICXX ON)  # the C API only, no deprecated C++ bindings
find_package(MPI COMPONENTS CXX QUIET)
option(BSTUNE_MPI "Build with MPI (default: on when MPI is found)" ${MPI_CXX_FOUND})
if(BSTUNE_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "BSTUNE_MPI=ON, but no MPI was found (apt-get install libopenmpi-dev)")
endif()
message(STATUS "bstune: MPI ${BSTUNE_MPI}")

# HDF5 (simulate --trace hdf5): on when Debian's libhdf5-dev is found, the serial flavour
# whatever hdf5.pc points to (cmake/BstuneHdf5.cmake). Without it, trace.h5 is refused with a
# message and everything else is the same.
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/BstuneHdf5.cmake)
bstune_find_hdf5(${BSTUNE_MPI})
option(BSTUNE_HDF5 "Build the HDF5 trace writer (default: on when HDF5 is found)"
       ${BSTUNE_HDF5_FOUND})
if(BSTUNE_HDF5 AND NOT BSTUNE_HDF5_FOUND)
  message(FATAL_ERROR "BSTUNE_HDF5=ON, but no usable HDF5 was found: ${BSTUNE_HDF5_NOTE}")
endif()
if(BSTUNE_HDF5)
  message(STATUS "bstune: HDF5 ON (${BSTUNE_HDF5_FLAVOUR}: ${BSTUNE_HDF5_INCLUDE_DIRS})")
else()
  message(STATUS "bstune: HDF5 OFF (${BSTUNE_HDF5_NOTE})")
endif()

include(GNUInstallDirs)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(NLopt 2.7 REQUIRED)
find_package(Threads REQUIRED)
# FMUs (plants from the user's simulator): libzip unpacks the archive, expat reads its
# modelDescription.xml (Debian's libzip-dev and libexpat1-dev). libzip through pkg-config: its
# CMake package names the zipcmp and zipmerge tools, which Debian ships in another package.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip>=1.7)
find_package(EXPAT 2.2 REQUIRED)

set(BSTUNE_WARNINGS -Wall -Wextra -Wpedantic)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 reports std::string concatenation as overlapping memcpy (GCC bug 105329).
  list(APPEND BSTUNE_WARNINGS -Wno-restrict)
endif()
if(BSTUNE_SANITIZE)
  # C++ only: the C sources are the test FMUs (tests/fmu/), built as a user's FMU is, by the C
  # compiler (GCC) without a sanitizer runtime of their own, and loaded into the sanitized process.
  add_compile_options("$<$<COMPILE_LANGUAGE:CXX>:-fsanitize=address,undefined;-fno-omit-frame-pointer;-fno-sanitize-recover=undefined>")
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    # cmake/ubsan_ignorelist.txt says why.
    add_compile_options("$<$<COMPILE_LANGUAGE:CXX>:-fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/cmake/ubsan_ignorelist.txt>")
  endif()
  add_link_options("$<$<LINK_LANGUAGE:CXX>:-fsanitize=address,undefined>")
  # Eigen switches to its own aligned allocator under ASan, while Debian's prebuilt libceres.a uses
  # malloc/free directly: mixing the two instantiations frees a pointer malloc never returned.
  # ASan's malloc is 16-byte aligned on x86-64, so keep Eigen on malloc like libceres.a.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()
if(BSTUNE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "BSTUNE_FUZZ needs clang's libFuzzer: configure with CXX=clang++")
  endif()
endif()

# The layers, one folder each; imports only downward (tests/layering_test.cc holds the order):
#   model -> control -> sim -> vehicle -> {identify, tune, bench} -> io -> app -> cli
# bstune::control is what an embedded user links: the model and the controllers, with Eigen and
# the header-only ceres/jet.h, and no solver library, JSON or threads.
configure_file(cmake/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/bstune/version.h @ONLY)
file(GLOB BSTUNE_CONTROL_SOURCES CONFIGURE_DEPENDS
     src/common.cc src/format.cc src/model/*.cc src/control/*.cc)
add_library(bstune_control ${BSTUNE_CONTROL_SOURCES})
add_library(bstune::control ALIAS bstune_control)
set_target_properties(bstune_control PROPERTIES EXPORT_NAME control POSITION_INDEPENDENT_CODE ON)
target_include_directories(bstune_control PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# ceres/jet.h only: Ceres's include directories (not its library), the compiler's own left out.
get_target_property(BSTUNE_CERES_INCLUDES Ceres::ceres INTERFACE_INCLUDE_DIRECTORIES)
if(BSTUNE_CERES_INCLUDES)
  list(REMOVE_ITEM BSTUNE_CERES_INCLUDES ${CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES})
  if(BSTUNE_CERES_INCLUDES)
    target_include_directories(bstune_control SYSTEM PUBLIC ${BSTUNE_CERES_INCLUDES})
  endif()
endif()
# The libraries' internal headers (src/LAYER/x.h, included as "LAYER/x.h"; src/x.h as "x.h"):
# the laws' bodies that a layer above instantiates on its lanes (docs/architecture.md).
target_include_directories(bstune_control PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(bstune_control PUBLIC cxx_std_20)
target_compile_options(bstune_control PRIVATE ${BSTUNE_WARNINGS})
target_link_libraries(bstune_control PUBLIC Eigen3::Eigen)

# bstune::bstune: simulation, the vehicle, identification (Ceres), tuning (NLopt), file formats
# (nlohmann-json) and the workflows.
file(GLOB BSTUNE_SOURCES CONFIGURE_DEPENDS
     src/sim/*.cc src/sim/integrators/*.cc src/vehicle/*.cc src/fmi/*.cc src/bench/*.cc src/identify/*.cc src/tune/*.cc src/io/*.cc src/app/*.cc
     src/dist/*.cc)
if(BSTUNE_FUZZ)
  # libFuzzer's coverage instrumentation on the parsers only (io/ and the error type): it
  # guides the fuzzer through the formats, and leaves the numerical core, where the unit tests
  # spend their time under the sanitizers, at full speed (instrumented everywhere, the sanitizer
  # run of the tests took twice as long). The parsers are compiled as a target of their own, so
  # that they are batched as the rest (CMake compiles a source with options of its own alone).
  file(GLOB BSTUNE_PARSER_SOURCES CONFIGURE_DEPENDS src/io/*.cc src/fmi/model_description.cc)
  list(REMOVE_ITEM BSTUNE_SOURCES ${BSTUNE_PARSER_SOURCES})
  add_library(bstune_parsers OBJECT ${BSTUNE_PARSER_SOURCES})
  set_target_properties(bstune_parsers PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_compile_options(bstune_parsers PRIVATE ${BSTUNE_WARNINGS} -fsanitize=fuzzer-no-link)
  target_link_libraries(bstune_parsers PRIVATE bstune_control Ceres::ceres
                                               nlohmann_json::nlohmann_json NLopt::nlopt)
  target_include_directories(bstune_parsers PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  if(BSTUNE_HDF5)
    target_include_directories(bstune_parsers PRIVATE ${BSTUNE_HDF5_INCLUDE_DIRS})
  endif()
  set_source_files_properties(src/common.cc PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
endif()
add_library(bstune ${BSTUNE_SOURCES})
if(BSTUNE_FUZZ)
  target_sources(bstune PRIVATE $<TARGET_OBJECTS:bstune_parsers>)
endif()
add_library(bstune::bstune ALIAS bstune)
set_target_properties(bstune PROPERTIES EXPORT_NAME bstune POSITION_INDEPENDENT_CODE ON)
target_compile_options(bstune PRIVATE ${BSTUNE_WARNINGS})
target_include_directories(bstune PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(bstune PUBLIC bstune_control Threads::Threads
                             PRIVATE Ceres::ceres nlohmann_json::nlohmann_json NLopt::nlopt
                                     PkgConfig::LIBZIP EXPAT::EXPAT ${CMAKE_DL_LIBS})
if(BSTUNE_HDF5)
  target_include_directories(bstune PRIVATE ${BSTUNE_HDF5_INCLUDE_DIRS})
  target_link_libraries(bstune PRIVATE ${BSTUNE_HDF5_LIBRARIES})
  set_source_files_properties(src/io/trace_hdf5.cc PROPERTIES COMPILE_DEFINITIONS BSTUNE_HAVE_HDF5=1)
else()
  set_source_files_properties(src/io/trace_hdf5.cc PROPERTIES COMPILE_DEFINITIONS BSTUNE_HAVE_HDF5=0)
endif()
if(BSTUNE_MPI)
  target_link_libraries(bstune PRIVATE MPI::MPI_CXX)
  set_source_files_properties(src/dist/mpi_team.cc PROPERTIES COMPILE_DEFINITIONS BSTUNE_HAVE_MPI=1)
else()
  set_source_files_properties(src/dist/mpi_team.cc PROPERTIES COMPILE_DEFINITIONS BSTUNE_HAVE_MPI=0)
endif()

# The multiple-shooting residuals differentiate eq. (83) on a 17-wide Jet. GCC caps inlining by
# the growth of the translation unit, and in this (small) file the cap leaves Eigen's kernels of
# the Jet arithmetic out of line: identification then takes 35 % longer (BM_IdentifyFree, 60 000
# samples: 4.8 s against 3.6 s; callgrind: 4.9 against 3.1 G instructions).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/identify/shooting.cc PROPERTIES
                              COMPILE_OPTIONS "--param=inline-unit-growth=200")
endif()

# The lock-step kernel must round as the scalar path does: no fused multiply-adds (GCC contracts
# a*b + c by default in GNU mode, Clang within an expression, wherever the target has FMA), and
# its 8-double vector types cross no function boundary it does not inline (-Wno-psabi: the
# warning about their calling convention on targets without AVX-512 concerns no call made).
set_source_files_properties(src/tune/lockstep.cc src/tune/lockstep_kernel.cc PROPERTIES
                            COMPILE_OPTIONS "-ffp-contract=off;-fno-math-errno;-Wno-psabi")

file(GLOB BSTUNE_CLI_SOURCES CONFIGURE_DEPENDS src/cli/*.cc)
add_executable(bstune_cli ${BSTUNE_CLI_SOURCES})
set_target_properties(bstune_cli PROPERTIES OUTPUT_NAME bstune)
target_compile_options(bstune_cli PRIVATE ${BSTUNE_WARNINGS})
# Where `bstune pipeline` finds the shipped tuning/ directory when run outside the source tree.
target_compile_definitions(bstune_cli PRIVATE
  BSTUNE_INSTALLED_TUNING_DIR="${CMAKE_INSTALL_FULL_DATADIR}/bstune/tuning")
target_link_libraries(bstune_cli PRIVATE bstune CLI11::CLI11)

# The generic controller binary of every FMU `bstune export-fmu` writes: bstune::control (static,
# position-independent) and the FMI 2.0 and 3.0 functions, nothing else exported.
add_library(bstune_controller_fmu MODULE src/fmi/controller_fmu/controller_fmu.cc
            src/fmi/controller_fmu/controller_fmu2.cc src/fmi/controller_fmu/controller_fmu3.cc
            src/fmi/controller_fmu_config.cc)
set_target_properties(bstune_controller_fmu PROPERTIES OUTPUT_NAME bstune_controller PREFIX ""
                      CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
                      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/lib/bstune)
target_include_directories(bstune_controller_fmu PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_options(bstune_controller_fmu PRIVATE ${BSTUNE_WARNINGS})
target_link_libraries(bstune_controller_fmu PRIVATE bstune_control)
target_link_options(bstune_controller_fmu PRIVATE -Wl,--exclude-libs,ALL
                    $<$<NOT:$<BOOL:${BSTUNE_SANITIZE}>>:-Wl,--no-undefined>)
add_dependencies(bstune_cli bstune_controller_fmu)
install(TARGETS bstune_controller_fmu LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/bstune)
# Where DefaultControllerBinary (app/export_fmu_job.h) looks: this build, then the installation
# beside the running executable (relative to its bin/), then the configured prefix.
file(RELATIVE_PATH BSTUNE_CONTROLLER_FMU_FROM_BIN ${CMAKE_INSTALL_FULL_BINDIR}
     ${CMAKE_INSTALL_FULL_LIBDIR}/bstune/bstune_controller.so)
target_compile_definitions(bstune PRIVATE
  BSTUNE_CONTROLLER_FMU_BUILD="$<TARGET_FILE:bstune_controller_fmu>"
  BSTUNE_CONTROLLER_FMU_FROM_BIN="${BSTUNE_CONTROLLER_FMU_FROM_BIN}"
  BSTUNE_CONTROLLER_FMU_INSTALLED="${CMAKE_INSTALL_FULL_LIBDIR}/bstune/bstune_controller.so")
set(BSTUNE_BATCHED_TARGETS bstune_control bstune bstune_cli)
if(BSTUNE_FUZZ)
  list(APPEND BSTUNE_BATCHED_TARGETS bstune_parsers)
endif()
set_target_properties(${BSTUNE_BATCHED_TARGETS} PROPERTIES UNITY_BUILD ${BSTUNE_UNITY_BUILD}
                      UNITY_BUILD_BATCH_SIZE ${BSTUNE_UNITY_BATCH_SIZE})

# Installation and package config: find_package(bstune), then link bstune::control (the
# controllers alone) or bstune::bstune (everything).
include(CMakePackageConfigHelpers)
install(TARGETS bstune_control bstune bstune_cli EXPORT bstuneTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/bstune DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/include/bstune/version.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/bstune)
install(EXPORT bstuneTargets NAMESPACE bstune:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bstune)
configure_package_config_file(cmake/bstuneConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/bstuneConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bstune)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/bstuneConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bstuneConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/bstuneConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bstune)
install(DIRECTORY tuning/ DESTINATION ${CMAKE_INSTALL_DATADIR}/bstune/tuning)

# The Python module (python/): on when pybind11 and Python's headers are found (Debian's
# pybind11-dev and python3-dev), off in the sanitizer build (an instrumented module needs the
# sanitizer's runtime preloaded into python3).
set(BSTUNE_PYTHON_DEFAULT OFF)
if(NOT BSTUNE_SANITIZE)
  # Debian's python3, where python3-numpy and python3-pytest install, before another on PATH.
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 3.9 COMPONENTS Interpreter Development.Module QUIET)
  find_package(pybind11 2.6 CONFIG QUIET)
  if(Python3_FOUND AND pybind11_FOUND)
    set(BSTUNE_PYTHON_DEFAULT ON)
  endif()
endif()
option(BSTUNE_PYTHON "Build the Python module (default: on when pybind11 and Python are found)"
       ${BSTUNE_PYTHON_DEFAULT})
if(BSTUNE_PYTHON AND (NOT Python3_FOUND OR NOT pybind11_FOUND))
  message(FATAL_ERROR "BSTUNE_PYTHON=ON, but pybind11 or Python's headers were not found "
                      "(apt-get install pybind11-dev python3-dev)")
endif()
message(STATUS "bstune: Python ${BSTUNE_PYTHON}")

if(BSTUNE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(BSTUNE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(BSTUNE_FUZZ)
  add_subdirectory(fuzz)
endif()

if(BSTUNE_PYTHON)
  add_subdirectory(python)
endif()
