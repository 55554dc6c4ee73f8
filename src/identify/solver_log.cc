// Ceres logs through glog; its warnings are the solver's business, not the user's, unless asked.
#include <glog/logging.h>

#include "bstune/identify/identify.h"

namespace bstune {

void SetSolverLog(bool verbose) {
  FLAGS_minloglevel = verbose ? google::GLOG_INFO : google::GLOG_ERROR;
}

}  // namespace bstune
