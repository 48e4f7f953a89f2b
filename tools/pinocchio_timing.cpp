// Native Pinocchio timing of RNEA, CRBA, ABA and their derivatives on a URDF, for the
// sea-mpc "within 2x of Pinocchio" comparison.  Build and run with
// tools/pinocchio_cpp_timing.sh (compiles against the headers and libpinocchio that the
// `pin` wheel ships; nothing is committed but this source and the JSON it prints).
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/fwd.hpp>

#include <pinocchio/parsers/urdf.hpp>
#include <pinocchio/multibody/sample-models.hpp>

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <vector>


// thread CPU time in ns (not advanced while the thread is preempted: the machine is shared)
static double cpu_ns() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e9 + ts.tv_nsec;
}

// median over `batches` of the mean thread-CPU time per call (ns) of `per_batch` calls
static double median_ns(const std::function<void()>& f, int batches, int per_batch) {
  for (int i = 0; i < per_batch; ++i) f();  // warm-up
  std::vector<double> t;
  t.reserve(batches);
  for (int b = 0; b < batches; ++b) {
    double t0 = cpu_ns();
    for (int i = 0; i < per_batch; ++i) f();
    double t1 = cpu_ns();
    t.push_back((t1 - t0) / per_batch);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

// the same with wall-clock time (std::chrono::steady_clock), comparable to criterion's
// wall-clock medians taken in the same run (tools/same_run_timing.sh)
static double median_wall_ns(const std::function<void()>& f, int batches, int per_batch) {
  using clk = std::chrono::steady_clock;
  for (int i = 0; i < per_batch; ++i) f();  // warm-up
  std::vector<double> t;
  t.reserve(batches);
  for (int b = 0; b < batches; ++b) {
    auto t0 = clk::now();
    for (int i = 0; i < per_batch; ++i) f();
    auto t1 = clk::now();
    t.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / per_batch);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s NAME URDF [NAME URDF ...]\n", argv[0]);
    return 2;
  }
  std::printf("{\n");
  for (int r = 1; r + 1 < argc; r += 2) {
    pinocchio::Model model;
    pinocchio::urdf::buildModel(argv[r + 1], model);
    pinocchio::Data data(model);
    std::mt19937 gen(7);
    std::uniform_real_distribution<double> uq(-3.0, 3.0), uv(-2.0, 2.0), ua(-5.0, 5.0);
    Eigen::VectorXd q(model.nq), v(model.nv), a(model.nv);
    for (int i = 0; i < model.nv; ++i) { q[i] = uq(gen); v[i] = uv(gen); a[i] = ua(gen); }
    const int B = 201, N = 2000;
    double rnea = median_ns([&] { pinocchio::rnea(model, data, q, v, a); }, B, N);
    double crba = median_ns([&] { pinocchio::crba(model, data, q); }, B, N);
    double aba = median_ns([&] { pinocchio::aba(model, data, q, v, a); }, B, N);
    double rnea_wall = median_wall_ns([&] { pinocchio::rnea(model, data, q, v, a); }, B, N);
    double crba_wall = median_wall_ns([&] { pinocchio::crba(model, data, q); }, B, N);
    double drnea = median_ns([&] { pinocchio::computeRNEADerivatives(model, data, q, v, a); }, B, N / 4);
    double daba = median_ns([&] { pinocchio::computeABADerivatives(model, data, q, v, a); }, B, N / 4);
    std::printf("  \"%s\": {\"nv\": %d, \"rnea_ns\": %.1f, \"crba_ns\": %.1f, \"aba_ns\": %.1f, "
                "\"rnea_derivatives_ns\": %.1f, \"aba_derivatives_ns\": %.1f, "
                "\"rnea_wall_ns\": %.1f, \"crba_wall_ns\": %.1f}%s\n",
                argv[r], model.nv, rnea, crba, aba, drnea, daba, rnea_wall, crba_wall, (r + 3 < argc) ? "," : "");
  }
  std::printf("}\n");
  return 0;
}
