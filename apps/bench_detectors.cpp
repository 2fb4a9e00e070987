#include "bench_detectors.h"

#include "core/torch_api.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <ctime>
#include <functional>

#include "core/error.h"
#include "core/timer.h"
#include "io/image.h"
#include "proxy/detectors.h"
#include "proxy/front_end.h"

namespace mshape::proxy {

namespace {

double cpu_now_ms() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

DetectorTiming time_it(const std::string& name, const DetectorBenchOptions& o,
                       const std::function<void()>& f) {
  for (int i = 0; i < o.warmup; ++i) f();
  std::vector<double> wall;
  const double c0 = cpu_now_ms();
  for (int i = 0; i < o.repeats; ++i) {
    const Timer t0;
    f();
    wall.push_back(t0.ms());
  }
  DetectorTiming t;
  t.name = name;
  t.cpu_ms = (cpu_now_ms() - c0) / o.repeats;
  std::sort(wall.begin(), wall.end());
  t.min_ms = wall.front();
  t.median_ms = wall[wall.size() / 2];
  spdlog::info("bench proxy: {} median {:.1f} ms, min {:.1f} ms, cpu {:.1f} ms", name, t.median_ms,
               t.min_ms, t.cpu_ms);
  return t;
}

}  // namespace

std::vector<DetectorTiming> bench_detectors(const DetectorBenchOptions& o) {
  MSHAPE_CHECK(o.repeats >= 1 && o.warmup >= 0, "bench proxy: repeats >= 1 and warmup >= 0");
  std::vector<DetectorTiming> out;
  const std::string dir = o.models_dir + "/";
  for (const char* name : {"thunder", "lightning"}) {
    const MoveNet net(dir + "movenet-" + name + ".json");
    const int R = net.resolution();
    const at::Tensor x = torch::randint(0, 256, {1, R, R, 3}, torch::kInt);
    out.push_back(time_it(name, o, [&] { net.run(x); }));
  }
  for (const SegmentationModel m : {SegmentationModel::kSelfie, SegmentationModel::kBlazePose}) {
    const PersonSegmenter net(dir + segmentation_model_files(m).at(0));
    const at::Tensor x = torch::rand({1, net.resolution(), net.resolution(), 3});
    out.push_back(time_it(std::string(enum_name(m)), o, [&] { net.run(x); }));
  }
  if (!o.image.empty()) {
    const cv::Mat photo = io::load_image_rgb(o.image);
    for (const char* name : {"thunder", "lightning"}) {
      FrontEndOptions fo;
      fo.embedded.models_dir = o.models_dir;
      fo.embedded.keypoint_model = parse_enum<KeypointModel>(name, "bench proxy");
      const auto fe = make_front_end(fo, encoding::ProxyEncoding{});  // 256², the paper's
      out.push_back(
          time_it(std::string("front_end_") + name, o, [&] { fe->process(photo, o.image); }));
    }
  }
  return out;
}

}  // namespace mshape::proxy
