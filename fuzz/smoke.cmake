# One smoke run of a fuzz target under ctest: a fresh scratch corpus (so every run does the same
# work), then the fuzzer with the given arguments; fails when libFuzzer reports a finding.
# -DFUZZER=path -DSCRATCH=dir -DARGS=list
file(REMOVE_RECURSE ${SCRATCH})
file(MAKE_DIRECTORY ${SCRATCH})
execute_process(COMMAND ${FUZZER} ${ARGS} ${SCRATCH} ${CORPORA} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${FUZZER}: libFuzzer reported a finding (exit ${rc}); see its output above")
endif()
