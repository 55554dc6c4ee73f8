#include "bstune/control/riccati.h"

#include <algorithm>

namespace bstune {

Eigen::MatrixXd SolveDiscreteRiccati(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G,
                                     const Eigen::MatrixXd& Q) {
  const Eigen::Index m = A.rows();
  Eigen::MatrixXd Ak = A, Gk = G, H = Q;
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(m, m);
  for (int k = 0; k < 100; ++k) {
    const Eigen::MatrixXd W = (I + Gk * H).partialPivLu().inverse();
    const Eigen::MatrixXd A1 = Ak * W * Ak;
    const Eigen::MatrixXd G1 = Gk + Ak * W * Gk * Ak.transpose();
    const Eigen::MatrixXd H1 = H + Ak.transpose() * H * W * Ak;
    const double change = (H1 - H).norm() / std::max(1.0, H1.norm());
    Ak = A1;
    Gk = G1;
    H = 0.5 * (H1 + H1.transpose());
    if (change < 1e-13) break;
  }
  return H;
}

}  // namespace bstune
