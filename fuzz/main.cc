// libFuzzer's entry point for the target named by BSTUNE_FUZZ_TARGET (one binary per target).
#include "targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return bstune::fuzz::RunOne(BSTUNE_FUZZ_TARGET, data, size);
}
