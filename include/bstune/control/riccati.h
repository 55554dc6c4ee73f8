// The discrete algebraic Riccati equation, solved by the structured doubling algorithm: the
// LQR baseline's design and the check of the Kalman filter's steady state use this one solver.
#pragma once

#include <Eigen/Dense>

namespace bstune {

/// The stabilising solution X of X = Aᵀ X A − Aᵀ X B (R + Bᵀ X B)⁻¹ Bᵀ X A + Q, given
/// G = B R⁻¹ Bᵀ, by structured doubling (quadratic convergence: at most 100 doublings, until
/// the relative change is below 1e-13). A filter's equation X = A X Aᵀ − A X Hᵀ (H X Hᵀ + R)⁻¹
/// H X Aᵀ + Q is its dual: pass Aᵀ and G = Hᵀ R⁻¹ H. Not finite when no stabilising solution
/// exists; the caller checks.
Eigen::MatrixXd SolveDiscreteRiccati(const Eigen::MatrixXd& A, const Eigen::MatrixXd& G,
                                     const Eigen::MatrixXd& Q);

}  // namespace bstune
