#include "evolve/gp.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace orni::evolve {

double matern52(const GpKernel& k, double r) {
  const double s = std::sqrt(5.0) * r / k.length_scale;
  return k.signal_variance * (1 + s + s * s / 3) * std::exp(-s);
}

Gp::Gp(int dims, GpKernel kernel) : dims_(dims), kernel_(kernel) {
  if (dims < 1) throw std::invalid_argument("a Gaussian process needs at least one input");
  if (!(kernel.length_scale > 0) || !(kernel.signal_variance > 0) || !(kernel.noise > 0)) {
    throw std::invalid_argument("the Gaussian process's length scale, signal variance and noise "
                                "must be positive");
  }
}

double Gp::k(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const {
  return matern52(kernel_, (a - b).norm());
}

void Gp::add(const std::vector<double>& x, double y) {
  if (static_cast<int>(x.size()) != dims_) {
    throw std::invalid_argument("a Gaussian process input of " + std::to_string(x.size()) +
                                " values, not " + std::to_string(dims_));
  }
  xs_.push_back(Eigen::Map<const Eigen::VectorXd>(x.data(), dims_));
  ys_.push_back(y);
  const Eigen::Index n = static_cast<Eigen::Index>(xs_.size());
  Eigen::MatrixXd K(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j <= i; ++j) {
      K(i, j) = K(j, i) = k(xs_[static_cast<std::size_t>(i)], xs_[static_cast<std::size_t>(j)]);
    }
    K(i, i) += kernel_.noise;
  }
  llt_.compute(K);
  alpha_ = llt_.solve(Eigen::Map<const Eigen::VectorXd>(ys_.data(), n));
}

Gp::Posterior Gp::predict(const std::vector<double>& x) const {
  if (static_cast<int>(x.size()) != dims_) {
    throw std::invalid_argument("a Gaussian process input of " + std::to_string(x.size()) +
                                " values, not " + std::to_string(dims_));
  }
  const Eigen::Map<const Eigen::VectorXd> at(x.data(), dims_);
  Posterior p;
  p.variance = kernel_.signal_variance;
  if (xs_.empty()) return p;
  Eigen::VectorXd ks(static_cast<Eigen::Index>(xs_.size()));
  for (std::size_t i = 0; i < xs_.size(); ++i) ks(static_cast<Eigen::Index>(i)) = k(at, xs_[i]);
  p.mean = ks.dot(alpha_);
  const Eigen::VectorXd v = llt_.matrixL().solve(ks);
  p.variance = std::max(0.0, kernel_.signal_variance - v.squaredNorm());
  return p;
}

}  // namespace orni::evolve
