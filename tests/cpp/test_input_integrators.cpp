// A dynamic extension's integrators on the controller's side (input_integrators.hpp), in C++ alone:
// - InputIntegrators against the closed form of a double integrator in front of input 0 of two
//   (the quadrotor's T, T'), written out here, and the extended measurement's layout;
// - no heap allocation in extend/advance, nor in SampledStep::step;
// - load_step from a version-5 design file: the step is the controller's step on the extended
//   measurement, u = C xi + D v; a file without extension lines is the controller's step;
// - refused, naming what is wrong: bad sizes, repeated positions, a file whose extension lines
//   do not fit the model.

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "this test must be compiled with -DEIGEN_RUNTIME_NO_MALLOC"
#endif

#include <pi_robust/design_io.hpp>
#include <pi_robust/input_integrators.hpp>
#include <pi_robust/models/three_mass_chain.hpp>

#include <sstream>
#include <vector>

#include "paper_loop.hpp"
#include "test_support.hpp"

#include "counting_new.hpp"

namespace {

using namespace pi_robust_test;
using pi_robust::InputIntegrators;
using pi_robust::ThreeMassChain;
using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;

/// T, T' in front of input 0 of two, v = (T'', w) held over ts: the exact step and the thrust's
/// mean over the sample (T + ts/2 T' + ts^2/6 T''), as pi_robust.design.input_integrators gives.
InputIntegrators double_integrator(double ts, const std::vector<int>& positions, double t0) {
  Eigen::MatrixXd a(2, 2), b = Eigen::MatrixXd::Zero(2, 2), c = Eigen::MatrixXd::Zero(2, 2),
      d = Eigen::MatrixXd::Identity(2, 2);
  a << 1.0, ts, 0.0, 1.0;
  b(0, 0) = ts * ts / 2.0;
  b(1, 0) = ts;
  c(0, 0) = 1.0;
  c(0, 1) = ts / 2.0;
  d(0, 0) = ts * ts / 6.0;
  return InputIntegrators(a, b, c, d, positions, Eigen::Vector2d(t0, 0.0));
}

void integrators_match_the_closed_form() {
  const double ts = 1e-3, t0 = 4.905;
  InputIntegrators xi = double_integrator(ts, {3, 1}, t0);
  PR_CHECK(xi.states() == 2 && xi.inputs() == 2 && xi.position(0) == 3 && xi.position(1) == 1);
  // the extended measurement: plant rows in order, T at 3, T' at 1
  Eigen::Vector3d plant(10.0, 20.0, 30.0);
  Eigen::Matrix<double, 5, 1> ext;
  Eigen::Vector2d v(2.0, -1.5), u;
  const long before = g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  xi.extend(plant, ext);
  // constant T'' = 2 for n samples: T' = 2 n ts, T = t0 + (n ts)^2, the mean over sample n:
  // t0 + ((n + 1)^3 - n^3) ts^2 / 3 (the integral of t0 + t^2 over it, divided by ts)
  double worst = 0.0;
  for (int n = 0; n < 100; ++n) {
    xi.advance(v, u);
    const double mean = t0 + ((n + 1.0) * (n + 1.0) * (n + 1.0) - n * n * n) * ts * ts / 3.0;
    worst = std::max({worst, std::abs(u(0) - mean), std::abs(u(1) - v(1))});
  }
  Eigen::internal::set_is_malloc_allowed(true);
  PR_CHECK(g_news.load() == before);
  PR_CHECK(ext(0) == 10.0 && ext(1) == 0.0 && ext(2) == 20.0 && ext(3) == t0 && ext(4) == 30.0);
  PR_CHECK(worst < 1e-13);
  PR_CHECK(std::abs(xi.state()(0) - (t0 + 0.01)) < 1e-13 && std::abs(xi.state()(1) - 0.2) < 1e-13);
  xi.reset();
  PR_CHECK(xi.state()(0) == t0 && xi.state()(1) == 0.0);
  xi.reset(Eigen::Vector2d(1.0, 2.0));
  PR_CHECK(xi.state()(0) == 1.0 && xi.state()(1) == 2.0);
  // none: u = v, the measurement unchanged
  InputIntegrators none(2);
  none.advance(v, u);
  Eigen::Vector3d same;
  none.extend(plant, same);
  PR_CHECK(none.states() == 0 && u == v && same == plant);
}

void integrators_refuse_what_does_not_fit() {
  const Eigen::MatrixXd i2 = Eigen::MatrixXd::Identity(2, 2);
  const Eigen::Vector2d x0 = Eigen::Vector2d::Zero();
  PR_CHECK(throws_invalid([&] { InputIntegrators(i2, i2, i2, i2, std::vector<int>{1, 1}, x0); }, "position 1 is given twice"));
  PR_CHECK(throws_invalid([&] { InputIntegrators(i2, i2, i2, i2, std::vector<int>{0}, x0); }, "positions must have one entry per integrator (2)"));
  PR_CHECK(throws_invalid([&] { InputIntegrators(i2, i2.topRows(1), i2, i2, std::vector<int>{0, 1}, x0); }, "B must be 2 x 2, got 1 x 2"));
  Eigen::MatrixXd bad = i2;
  bad(0, 1) = std::nan("");
  PR_CHECK(throws_invalid([&] { InputIntegrators(bad, i2, i2, i2, std::vector<int>{0, 1}, x0); }, "A must be finite"));
  PR_CHECK(throws_invalid([&] { InputIntegrators(-1); }, "inputs must be in [0, 16]"));
  InputIntegrators xi(i2, i2, i2, i2, std::vector<int>{0, 1}, x0);
  PR_CHECK(throws_invalid([&] { xi.reset(Eigen::Vector3d::Zero()); }, "must have 2 finite entries"));
}

/// The paper's design as a design file (format version `version`), plus `extra` lines.
std::string paper_design(int version, const std::string& extra) { return paper_design_file(version) + extra; }

// One integrator in front of u1 (of two), measured as the model's third signal: not a real
// extension of the chain, a stand-in that exercises the file and the step on a compiled model.
const char* kExtension =
    "extension_positions 1 2\nextension_initial 1 0.5\nextension_a 1 1\nextension_b 2 0.0001 0\n"
    "extension_c 2 1 0\nextension_d 4 0.00005 0 0 1\n";

void load_step_runs_the_integrators_around_the_controller() {
  std::istringstream in(paper_design(5, kExtension));
  auto step = pi_robust::load_step<ThreeMassChain, pi_robust::PiObservers>(pi_robust::read_design(in), ThreeMassChain());
  PR_CHECK(step.plant_measurements() == 2 && step.integrators().states() == 1);
  Ctrl reference = paper_controller(1e-4);
  const Eigen::Vector2d y0(0.0, 0.0);
  step.reset(y0);
  reference.reset(Ctrl::Measurement(0.0, 0.0, 0.5));
  double xi = 0.5, worst = 0.0;
  bool no_heap = true;
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector2d y(1e-4 * k, -2e-4 * k);
    const long before = g_news.load();
    Eigen::internal::set_is_malloc_allowed(false);
    const ThreeMassChain::Input u = step.step(y);
    Eigen::internal::set_is_malloc_allowed(true);
    no_heap = no_heap && g_news.load() == before;
    const ThreeMassChain::Input v = reference.step(Ctrl::Measurement(y(0), y(1), xi));
    worst = std::max({worst, std::abs(u(0) - (xi + 0.00005 * v(0))), std::abs(u(1) - v(1))});
    xi += 1e-4 * v(0);
  }
  PR_CHECK(no_heap);
  PR_CHECK(worst == 0.0);
  PR_CHECK(std::abs(step.integrators().state()(0) - xi) <= 1e-15 * std::abs(xi));
  // without extension lines: the controller's own step
  std::istringstream plain(paper_design(4, ""));
  auto same = pi_robust::load_step<ThreeMassChain, pi_robust::PiObservers>(pi_robust::read_design(plain), ThreeMassChain());
  Ctrl c = paper_controller(1e-4);
  const Eigen::Vector3d y(0.01, -0.02, 0.03);
  same.reset(Eigen::Vector3d::Zero());
  c.reset(Eigen::Vector3d::Zero());
  PR_CHECK(same.plant_measurements() == 3 && same.step(y) == c.step(y));
  PR_CHECK(throws_invalid([&] { same.step(Eigen::Vector2d::Zero()); }, "the plant's measurements must have 3 entries, got 2"));
}

void a_file_whose_extension_does_not_fit_is_refused() {
  auto fails = [](const std::string& text, const std::string& needle) {
    try {
      std::istringstream bad(text);
      pi_robust::load_step<ThreeMassChain, pi_robust::PiObservers>(pi_robust::read_design(bad), ThreeMassChain());
    } catch (const std::runtime_error& e) {
      if (std::string(e.what()).find(needle) != std::string::npos) return true;
      std::fprintf(stderr, "got: %s\n", e.what());
    }
    return false;
  };
  std::string ext = kExtension;
  PR_CHECK(fails(paper_design(5, std::string(ext).replace(ext.find("positions 1 2"), 13, "positions 1 7")),
                 "integrator 0 at measurement position 7, the model measures 3 signals"));
  PR_CHECK(fails(paper_design(5, std::string(ext).replace(ext.find("extension_d 4"), 27, "extension_d 3 0.00005 0 0")),
                 "'extension_d' has 3 values"));
  PR_CHECK(fails(paper_design(5, "extension_a 1 1\n"), "'extension_a' without 'extension_positions'"));
  PR_CHECK(fails(paper_design(5, std::string(ext).replace(ext.find("positions 1 2"), 13, "positions 1 -1")),
                 "extension_positions must be integers >= 0"));
  PR_CHECK(fails(paper_design(7, kExtension), "format version 7 was written by a newer pi_robust"));
  // the checksum: CRC-32's check value, then a file whose entry does not match what follows it
  PR_CHECK(pi_robust::design_crc32("123456789") == 0xCBF43926u && pi_robust::design_crc32("") == 0u);
  std::string plain = paper_design(4, "");
  const std::size_t eol = plain.find('\n') + 1;
  std::string body = plain.substr(eol), tokens, token;
  std::istringstream words(body);
  while (words >> token) tokens += (tokens.empty() ? "" : " ") + token;
  const std::string sum = "checksum 1 " + std::to_string(pi_robust::design_crc32(tokens)) + "\n";
  std::istringstream good(plain.substr(0, eol) + sum + body);
  pi_robust::load_step<ThreeMassChain, pi_robust::PiObservers>(pi_robust::read_design(good), ThreeMassChain());
  PR_CHECK(fails(plain.substr(0, eol) + sum + body.substr(0, body.size() - 3), "do not match its checksum"));
  // a file for another model (a model type that names itself, as the built-in one does)
  static_assert(pi_robust::detail::has_model_name<ThreeMassChain>::value, "the built-in model names itself");
  std::string other = paper_design(4, "");
  other.replace(other.find("model ThreeMassChain"), 20, "model MagneticLevitation");
  PR_CHECK(fails(other, "written for model 'MagneticLevitation', this model is 'ThreeMassChain'"));
}

}  // namespace

int main() {
  integrators_match_the_closed_form();
  integrators_refuse_what_does_not_fit();
  load_step_runs_the_integrators_around_the_controller();
  a_file_whose_extension_does_not_fit_is_refused();
  return pi_robust_test::finish("test_input_integrators");
}
