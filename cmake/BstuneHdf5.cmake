# bstune_find_hdf5(WITH_MPI): the HDF5 that simulate --trace hdf5 links, through Debian's
# pkg-config files. Sets BSTUNE_HDF5_FOUND, BSTUNE_HDF5_FLAVOUR ("serial" or "mpi"),
# BSTUNE_HDF5_INCLUDE_DIRS, BSTUNE_HDF5_LIBRARIES, BSTUNE_HDF5_SHARED_LIBRARY (the same flavour's
# libhdf5.so, for shared objects) and BSTUNE_HDF5_NOTE (why none, if none).
#
# The serial flavour is asked for by name (hdf5-serial.pc) before hdf5.pc: hdf5.pc is a Debian
# alternative that installing libsundials-dev, PETSc or Trilinos switches to the Open MPI build,
# whose archive needs MPI (a build without MPI then failed to link, H5mpi.o: MPI_Error_string).
# Serial HDF5 serves an MPI build as well (only the leader writes a trace). Where hdf5.pc is the
# only file and names an MPI flavour, it is used with MPI on (MPI's C library linked beside it)
# and left out with MPI off, saying so.
#
# The static archive is linked: the shared libhdf5 brings libcurl, OpenSSL and Kerberos (its S3
# driver), whose loading adds 10 ms to the start of every bstune command; the archive needs only
# libsz, zlib and libdl.
function(bstune_find_hdf5 with_mpi)
  set(found OFF)
  set(flavour "")
  set(note "")
  set(includes "")
  set(libraries "")
  find_package(PkgConfig QUIET)
  if(PkgConfig_FOUND)
    pkg_check_modules(BSTUNE_HDF5_SERIAL_PC QUIET hdf5-serial)
    if(BSTUNE_HDF5_SERIAL_PC_FOUND)
      set(flavour serial)
      set(includes ${BSTUNE_HDF5_SERIAL_PC_INCLUDE_DIRS})
      set(libdirs ${BSTUNE_HDF5_SERIAL_PC_LIBRARY_DIRS})
    else()
      pkg_check_modules(BSTUNE_HDF5_PC QUIET hdf5)
      if(BSTUNE_HDF5_PC_FOUND)
        set(includes ${BSTUNE_HDF5_PC_INCLUDE_DIRS})
        set(libdirs ${BSTUNE_HDF5_PC_LIBRARY_DIRS})
        if("${includes};${libdirs}" MATCHES "openmpi|mpich|/mpi")
          set(flavour mpi)
        else()
          set(flavour serial)
        endif()
      endif()
    endif()
    if(flavour STREQUAL "mpi" AND NOT with_mpi)
      set(note "the only HDF5 here is the MPI build (hdf5.pc: ${includes}) and MPI is off; "
               "apt-get install libhdf5-dev for the serial one, or configure with MPI")
    elseif(flavour)
      # One cache entry per flavour: a flavour found before is not taken for another.
      find_library(BSTUNE_HDF5_ARCHIVE_${flavour} NAMES libhdf5.a PATHS ${libdirs}
                   NO_DEFAULT_PATH)
      # The shared library, for a shared object that links bstune (the Python module): the
      # archive is not position-independent code.
      find_library(BSTUNE_HDF5_SHARED_${flavour} NAMES libhdf5.so PATHS ${libdirs}
                   NO_DEFAULT_PATH)
      find_library(BSTUNE_SZ_LIBRARY NAMES sz)
      find_package(ZLIB QUIET)
      if(BSTUNE_HDF5_ARCHIVE_${flavour} AND BSTUNE_SZ_LIBRARY AND ZLIB_FOUND)
        set(found ON)
        set(libraries ${BSTUNE_HDF5_ARCHIVE_${flavour}} ${BSTUNE_SZ_LIBRARY} ${ZLIB_LIBRARIES}
                      ${CMAKE_DL_LIBS} m)
        if(flavour STREQUAL "mpi")
          find_package(MPI COMPONENTS C QUIET)
          if(MPI_C_FOUND)
            list(APPEND libraries MPI::MPI_C)
          else()
            set(found OFF)
            set(note "the HDF5 here is the MPI build, and MPI's C library was not found")
          endif()
        endif()
      else()
        set(note "no static libhdf5.a in ${libdirs}, or no libsz or zlib")
      endif()
    else()
      set(note "no hdf5-serial.pc or hdf5.pc (apt-get install libhdf5-dev)")
    endif()
  else()
    set(note "no pkg-config")
  endif()
  set(BSTUNE_HDF5_FOUND ${found} PARENT_SCOPE)
  set(BSTUNE_HDF5_FLAVOUR "${flavour}" PARENT_SCOPE)
  set(BSTUNE_HDF5_INCLUDE_DIRS "${includes}" PARENT_SCOPE)
  set(BSTUNE_HDF5_LIBRARIES "${libraries}" PARENT_SCOPE)
  if(found AND BSTUNE_HDF5_SHARED_${flavour})
    set(BSTUNE_HDF5_SHARED_LIBRARY "${BSTUNE_HDF5_SHARED_${flavour}}" PARENT_SCOPE)
  else()
    set(BSTUNE_HDF5_SHARED_LIBRARY "" PARENT_SCOPE)
  endif()
  set(BSTUNE_HDF5_NOTE "${note}" PARENT_SCOPE)
endfunction()
