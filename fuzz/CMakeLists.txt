# libFuzzer targets, one per parser (fuzz/targets.cc). ctest runs each for a fixed number of
# executions from its seed corpus (label `fuzz`, the smoke run of scripts/test.sh);
# scripts/fuzz.sh is the long campaign (docs/fuzzing.md).
set(BSTUNE_FUZZ_TARGETS log_csv scenario tune_job bench_job model vehicle maneuver gains
                        signals set_spec journals log_csv_mapped log_declarations
                        model_description)
# Executions per target in the smoke run (a fixed count, not a time: the same work on any
# machine), and the input size libFuzzer grows to.
set(BSTUNE_FUZZ_SMOKE_RUNS 20000 CACHE STRING "libFuzzer executions per target under ctest")
set(BSTUNE_FUZZ_MAX_LEN 8192)

# The seed corpus of each target: the shipped files of its format (copied at configure time into
# the build tree) and the hand-written seeds and regressions in fuzz/corpus/NAME.
set(BSTUNE_FUZZ_SEEDS_log_csv data/ident_80kph.csv)
set(BSTUNE_FUZZ_SEEDS_scenario tuning/paper_example.json tuning/paper_example_levant.json
    tuning/paper_example_noise.json tuning/lane_keeping_80kph.json
    tuning/lane_keeping_model_80kph.json)
set(BSTUNE_FUZZ_SEEDS_tune_job tuning/paper_example_tune.json tuning/lane_keeping_tune_white_smc.json)
set(BSTUNE_FUZZ_SEEDS_bench_job tuning/bench_lane_keeping.json)
set(BSTUNE_FUZZ_SEEDS_model data/c_class_sedan_model.json)
set(BSTUNE_FUZZ_SEEDS_vehicle tuning/vehicles/c_class_sedan.json tuning/vehicles/suv.json)
set(BSTUNE_FUZZ_SEEDS_maneuver tuning/maneuvers/ident_80kph.json
    tuning/maneuvers/paper_lane_change_80kph.json)
set(BSTUNE_FUZZ_SEEDS_gains tuning/paper_example.json)
set(BSTUNE_FUZZ_SEEDS_signals tuning/paper_example.json)
set(BSTUNE_FUZZ_SEEDS_set_spec tuning/paper_example_tune.json)

add_library(bstune_fuzz_targets OBJECT targets.cc)
target_link_libraries(bstune_fuzz_targets PUBLIC bstune PRIVATE nlohmann_json::nlohmann_json)
target_include_directories(bstune_fuzz_targets PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_definitions(bstune_fuzz_targets PRIVATE BSTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(bstune_fuzz_targets PRIVATE ${BSTUNE_WARNINGS})

foreach(name IN LISTS BSTUNE_FUZZ_TARGETS)
  add_executable(fuzz_${name} main.cc)
  target_compile_definitions(fuzz_${name} PRIVATE BSTUNE_FUZZ_TARGET="${name}")
  target_compile_options(fuzz_${name} PRIVATE ${BSTUNE_WARNINGS} -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${name} PRIVATE bstune_fuzz_targets)
  # New inputs go to a scratch corpus in the build tree; the seeds are read only.
  set(scratch ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  set(seeds ${CMAKE_CURRENT_BINARY_DIR}/seeds/${name})
  file(MAKE_DIRECTORY ${seeds})
  foreach(seed IN LISTS BSTUNE_FUZZ_SEEDS_${name})
    configure_file(${PROJECT_SOURCE_DIR}/${seed} ${seeds}/ COPYONLY)
  endforeach()
  set(corpora ${seeds})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    list(APPEND corpora ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  endif()
  set(args -runs=${BSTUNE_FUZZ_SMOKE_RUNS} -seed=1 -timeout=20 -rss_limit_mb=2560
           -max_len=${BSTUNE_FUZZ_MAX_LEN} -print_final_stats=1
           -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/crash-${name}-)
  add_test(NAME Fuzz.${name}
           COMMAND ${CMAKE_COMMAND} -DFUZZER=$<TARGET_FILE:fuzz_${name}> -DSCRATCH=${scratch}
                   "-DARGS=${args}" "-DCORPORA=${corpora}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/smoke.cmake)
  set_tests_properties(Fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 600)
  if(TARGET sanitizer_tests)
    add_dependencies(sanitizer_tests fuzz_${name})
  endif()
endforeach()
