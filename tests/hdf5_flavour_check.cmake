# The HDF5 bstune links, whatever Debian's hdf5.pc alternative points to (issue 40, item 4): in a
# scratch directory of pkg-config files (the machine's alternatives untouched), hdf5.pc names the
# Open MPI build as libsundials-dev or PETSc leave it. With MPI off the serial flavour is picked
# by its own name; with hdf5.pc alone, MPI off gives no HDF5 and says why. Run with
# -DSOURCE_DIR, -DWORK_DIR, -DGENERATOR, -DSERIAL_PC (the machine's hdf5-serial.pc).
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR}/both ${WORK_DIR}/mpi_only)
string(CONCAT mpi_pc "prefix=/usr\nName: HDF5\nDescription: HDF5 - openmpi version\n"
       "Version: 1.10.8\nCflags: -I/usr/include/hdf5/openmpi\n"
       "Libs: -L/usr/lib/x86_64-linux-gnu/hdf5/openmpi -lhdf5\n")
file(WRITE ${WORK_DIR}/both/hdf5.pc "${mpi_pc}")
file(WRITE ${WORK_DIR}/mpi_only/hdf5.pc "${mpi_pc}")
file(COPY_FILE ${SERIAL_PC} ${WORK_DIR}/both/hdf5-serial.pc)

function(probe name libdir with_mpi expect)
  execute_process(
    COMMAND ${CMAKE_COMMAND} -E env PKG_CONFIG_LIBDIR=${libdir} PKG_CONFIG_PATH=
            ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/hdf5_flavour -B ${WORK_DIR}/build_${name}
            -G ${GENERATOR} -DBSTUNE_SOURCE_DIR=${SOURCE_DIR} -DWITH_MPI=${with_mpi}
    OUTPUT_VARIABLE out ERROR_VARIABLE err RESULT_VARIABLE rc)
  string(REGEX MATCH "probe: [^\n]*" line "${out}")
  if(rc OR NOT line MATCHES "${expect}")
    message(FATAL_ERROR "${name}: expected \"${expect}\", got \"${line}\" (rc ${rc})\n${err}")
  endif()
  message(STATUS "${name}: ${line}")
endfunction()

# hdf5.pc the MPI build, hdf5-serial.pc beside it: the serial one, with MPI off and on.
probe(both_mpi_off ${WORK_DIR}/both OFF "found=ON flavour=serial includes=/usr/include/hdf5/serial")
probe(both_mpi_on ${WORK_DIR}/both ON "found=ON flavour=serial includes=/usr/include/hdf5/serial")
# hdf5.pc alone, the MPI build: with MPI off, none (and the note says why).
probe(mpi_only_off ${WORK_DIR}/mpi_only OFF "found=OFF flavour=mpi .*note=the only HDF5 here is the MPI build")
