// A small Gaussian process regression (Rasmussen & Williams 2006, algorithm 2.1) for the stand's
// Intelligent Trial and Error (evolve/optimizer.hpp, `--optimizer ite`): zero prior mean (the
// caller models a residual over its own prior), the Matérn 5/2 kernel
//   k(x, x') = s2 (1 + sqrt(5) r / l + 5 r^2 / (3 l^2)) exp(-sqrt(5) r / l),  r = |x - x'|,
// and Gaussian observation noise of variance `noise`. No Debian package holds a GP with a
// predictive variance (limbo and libgp are not packaged; dlib has none), so it is written here
// with Eigen's Cholesky (LLT), refactored whole on every observation: the stand gives a few
// hundred at most.
#pragma once

#include <Eigen/Dense>
#include <vector>

namespace orni::evolve {

struct GpKernel {
  double length_scale = 0.4;  // l, in the inputs' units
  double signal_variance = 1.0;  // s2 = k(x, x)
  double noise = 0.001;        // the observation noise's variance
};

double matern52(const GpKernel& k, double r);

class Gp {
 public:
  Gp(int dims, GpKernel kernel);
  // One observation y at x (x.size() == dims); a point may be observed more than once.
  void add(const std::vector<double>& x, double y);
  std::size_t size() const { return xs_.size(); }
  // The posterior mean and variance of the latent function (without the noise) at x.
  struct Posterior {
    double mean = 0;
    double variance = 0;
  };
  Posterior predict(const std::vector<double>& x) const;

 private:
  double k(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const;
  int dims_;
  GpKernel kernel_;
  std::vector<Eigen::VectorXd> xs_;
  std::vector<double> ys_;
  Eigen::LLT<Eigen::MatrixXd> llt_;  // of K + noise I
  Eigen::VectorXd alpha_;            // (K + noise I)^-1 y
};

}  // namespace orni::evolve
