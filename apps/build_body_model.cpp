// build_body_model: builds the open body model and writes it in the SMPL npz
// layout (default data/body_models/open_body_neutral.npz, which every app
// uses unless the `body_model` config key names an SMPL file).
//
//   build_body_model [--out PATH] [--seed N] [--population N] [--log-level L]
#include <spdlog/spdlog.h>
#include <Eigen/Core>

#include <cstdio>
#include <exception>
#include <string>

#include "bodybuild/open_model.h"
#include "core/cli.h"
#include "core/log.h"

int main(int argc, char** argv) {
  mshape::Cli cli("build_body_model",
                  "Builds the open human body model (SMPL npz layout) deterministically.");
  std::string out = mshape::body::kDefaultBodyModelPath;
  std::string level = "info";
  mshape::body::OpenBodyOptions opt;
  cli.add_option("--out", out, "output .npz")->type_name("PATH");
  cli.add_option("--seed", opt.seed, "population sampling seed");
  cli.add_option("--population", opt.population, "bodies sampled for the shape PCA");
  cli.add_option("--log-level", level, "trace, debug, info, warn, error")->type_name("LEVEL");
  cli.parse_or_exit(argc, argv);
  try {
    mshape::LogOptions log;
    log.level = level;
    mshape::init_logging(log);
    const auto model = mshape::body::build_open_body_model(opt);
    mshape::body::save_open_body_model(out, model);
    const auto& ev = model.explained_variance_ratio;
    std::string evs;
    for (int k = 0; k < ev.size(); ++k) evs += fmt::format("{}{:.2f}", k ? " " : "", 100 * ev[k]);
    Eigen::VectorXd b = Eigen::VectorXd::Zero(model.num_betas());
    b[0] = 2;
    const double hp = mshape::body::stature(model.shaped_vertices(b));
    b[0] = -2;
    const double hm = mshape::body::stature(model.shaped_vertices(b));
    spdlog::info("wrote {}: V={} F={}, stature {:.3f} m (beta1 -2: {:.3f}, +2: {:.3f})", out,
                 model.num_vertices(), model.faces.rows(), mshape::body::stature(model.v_template),
                 hm, hp);
    spdlog::info("variance explained per direction (%): {} (total {:.2f})", evs, 100 * ev.sum());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "build_body_model: %s\n", e.what());
    return 1;
  }
  return 0;
}
