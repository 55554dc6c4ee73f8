# A probe of cmake/BstuneHdf5.cmake alone: which HDF5 it picks, with MPI on or off
# (-DWITH_MPI), from the pkg-config files the caller points PKG_CONFIG_LIBDIR at.
cmake_minimum_required(VERSION 3.25)
project(hdf5_flavour LANGUAGES CXX)
include(${BSTUNE_SOURCE_DIR}/cmake/BstuneHdf5.cmake)
bstune_find_hdf5(${WITH_MPI})
message(STATUS "probe: found=${BSTUNE_HDF5_FOUND} flavour=${BSTUNE_HDF5_FLAVOUR} "
               "includes=${BSTUNE_HDF5_INCLUDE_DIRS} note=${BSTUNE_HDF5_NOTE}")
