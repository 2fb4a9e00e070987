// The demo's interactive 3D viewer (demo/viewer.h): the files it writes, the
// input it rejects, and the page itself in a real headless browser (Debian's
// chromium, tests/common/headless_browser.h): it loads with no console error
// and draws the mesh, coloured by uncertainty; the network / refined toggle,
// the mesh list and a drag (OrbitControls) change what is drawn. A page whose
// three.js is missing must report errors (the check is not vacuous).
//
// Needs three.js (scripts/fetch_three.sh -> third_party/three, or
// $MSHAPE_THREE_DIR) and chromium (scripts/setup.sh, or $MSHAPE_CHROMIUM):
// without them the browser tests are SKIPPED with a warning, except under
// CI=true, where they FAIL (as tests/common/detector_models.h).
#include <catch2/catch.hpp>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "bodybuild/open_model.h"
#include "common/detector_models.h"  // running_under_ci()
#include "common/headless_browser.h"
#include "common/test_support.h"
#include "core/error.h"
#include "core/fs.h"
#include "demo/viewer.h"
#include "io/json_file.h"

namespace fs = std::filesystem;
using mshape::demo::ViewerMesh;
using mshape::demo::ViewerOptions;
using mshape::test::TempDir;

namespace {

// The open body model's mean and a heavier body, its faces, a made-up
// uncertainty (largest at the hands and feet, as the demo's): enough to look
// at, and the project's own topology.
struct TestBody {
  std::vector<float> mean, heavy, turned, unc;
  std::vector<int32_t> faces;
};

const TestBody& test_body() {
  static const TestBody b = [] {
    const auto m = mshape::body::build_open_body_model();
    TestBody t;
    Eigen::VectorXd betas = Eigen::VectorXd::Zero(m.num_betas());
    betas(0) = 2.0;
    betas(1) = -2.0;
    const Eigen::MatrixXd heavy = m.shaped_vertices(betas);
    const int nv = m.num_vertices();
    for (int v = 0; v < nv; ++v) {
      for (int c = 0; c < 3; ++c) {
        t.mean.push_back(float(m.v_template(v, c)));
        t.heavy.push_back(float(heavy(v, c)));
      }
      // Turned 90° about y (a "posed" mesh seen from its side).
      t.turned.push_back(float(m.v_template(v, 2)));
      t.turned.push_back(float(m.v_template(v, 1)));
      t.turned.push_back(float(-m.v_template(v, 0)));
      const double r = std::hypot(m.v_template(v, 0), m.v_template(v, 1) - 0.3);
      t.unc.push_back(float(0.004 + 0.02 * std::min(1.0, r / 0.9)));
    }
    for (int f = 0; f < int(m.faces.rows()); ++f)
      for (int c = 0; c < 3; ++c) t.faces.push_back(m.faces(f, c));
    return t;
  }();
  return b;
}

std::vector<ViewerMesh> test_meshes() {
  const auto& b = test_body();
  using V = mshape::demo::MeshVariant;
  return {{"fused shape (T-pose)", V::kNetwork, b.mean, b.unc},
          {"img1 posed", V::kNetwork, b.turned, b.unc},
          {"fused shape (T-pose)", V::kRefined, b.heavy, {}},
          {"img1 posed", V::kRefined, b.turned, b.unc}};
}

// third_party/three (or $MSHAPE_THREE_DIR) if fetched; "" after a WARN, or a
// FAIL under CI.
std::string three_dir() {
  const char* env = std::getenv("MSHAPE_THREE_DIR");
  const std::string dir = env && *env ? env : std::string(MSHAPE_SOURCE_DIR) + "/third_party/three";
  if (fs::exists(dir + "/three.min.js") && fs::exists(dir + "/OrbitControls.js")) return dir;
  const std::string msg = dir + "/three.min.js is missing: run `bash scripts/fetch_three.sh`";
  if (mshape::test::running_under_ci()) FAIL("CI=true and three.js is missing: " << msg);
  WARN("SKIPPED (viewer browser test, not run): " << msg);
  return "";
}

std::string chromium() {
  const std::string exe = mshape::test::find_chromium();
  if (!exe.empty()) return exe;
  const std::string msg =
      "no chromium on PATH: `apt-get install chromium` (scripts/setup.sh) or set MSHAPE_CHROMIUM";
  if (mshape::test::running_under_ci()) FAIL("CI=true and " << msg);
  WARN("SKIPPED (viewer browser test, not run): " << msg);
  return "";
}

// window.MSHAPE_VIEWER_DATA of a written meshes.js.
nlohmann::json read_meshes_js(const std::string& path) {
  const std::string js = mshape::read_text_file(path);
  const std::string head = "window.MSHAPE_VIEWER_DATA = ";
  const size_t at = js.find(head);
  REQUIRE(at != std::string::npos);
  const size_t end = js.rfind(';');
  REQUIRE(end != std::string::npos);
  return mshape::io::parse_json_text(js.substr(at + head.size(), end - at - head.size()), path);
}

template <class T>
std::vector<T> decode(const std::string& b64) {
  const auto bytes = mshape::test::base64_decode(b64);
  REQUIRE(bytes.size() % 4 == 0);
  std::vector<T> v(bytes.size() / 4);
  std::memcpy(v.data(), bytes.data(), bytes.size());  // the test host is little-endian
  return v;
}

std::string write_page(const std::string& dir) {
  const std::string page = dir + "/index.html";
  mshape::write_file_atomic(
      page,
      "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>viewer test</title></head>"
      "<body style=\"margin:10px;background:#fff;font-family:sans-serif\">\n<h2>3D view</h2>\n" +
          mshape::demo::viewer_html_block() + "</body></html>\n");
  return page;
}

struct Picture {
  int changed = 0, coloured = 0, total = 0;  // pixels unlike the background; strongly coloured
};

// The canvas area of a screenshot: pixels differing from the canvas's clear
// colour (sampled at its corner) by more than 24 in a channel, and those of
// them with a saturated colour (max - min channel > 60: the colour map; the
// plain colour and the grey clear colour are below it).
Picture canvas_picture(const std::vector<unsigned char>& png, const nlohmann::json& rect,
                       const std::string& save_as) {
  const cv::Mat img = cv::imdecode(png, cv::IMREAD_COLOR);  // BGR
  REQUIRE(!img.empty());
  if (!save_as.empty()) cv::imwrite(save_as, img);
  const int x0 = int(std::ceil(rect.at("x").get<double>())) + 2,
            y0 = int(std::ceil(rect.at("y").get<double>())) + 2;
  const int x1 =
      std::min(img.cols, int(rect.at("x").get<double>() + rect.at("width").get<double>()) - 2);
  const int y1 =
      std::min(img.rows, int(rect.at("y").get<double>() + rect.at("height").get<double>()) - 2);
  REQUIRE(x1 - x0 > 100);
  REQUIRE(y1 - y0 > 100);
  const cv::Vec3b bg = img.at<cv::Vec3b>(y0, x0);
  CHECK(int(bg[0]) == Approx(247).margin(3));  // #f4f5f7, the viewer's clear colour
  CHECK(int(bg[2]) == Approx(244).margin(3));
  Picture p;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const cv::Vec3b c = img.at<cv::Vec3b>(y, x);
      ++p.total;
      int diff = 0;
      for (int k = 0; k < 3; ++k) diff = std::max(diff, std::abs(int(c[k]) - int(bg[k])));
      if (diff > 24) {
        ++p.changed;
        const int hi = std::max({c[0], c[1], c[2]}), lo = std::min({c[0], c[1], c[2]});
        if (hi - lo > 60) ++p.coloured;
      }
    }
  return p;
}

std::string joined(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += "\n  " + l;
  return s.empty() ? " (none)" : s;
}

// The browser tests' viewer: test_meshes() written with the real three.js into
// tmp/out, whose path it returns, with *opt (three_dir set); *exe the chromium to
// open it with. "" (the test has nothing to run) where three.js or chromium is missing.
std::string write_browser_viewer(const TempDir& tmp, std::string* exe, ViewerOptions* opt) {
  const std::string three = three_dir();
  if (three.empty()) return "";
  *exe = chromium();
  if (exe->empty()) return "";
  const std::string out = tmp.sub("out");
  opt->three_dir = three;
  REQUIRE(mshape::demo::write_viewer(out, test_meshes(), test_body().faces, *opt));
  return out;
}

}  // namespace

TEST_CASE(
    "viewer: meshes.js holds every mesh and the faces exactly, and three.js and its licence are "
    "copied",
    "[viewer]") {
  TempDir tmp("mshape_test_viewer");
  // A stand-in three.js folder: the writer copies, it does not parse.
  const std::string three = tmp.sub("three");
  mshape::write_file_atomic(three + "/three.min.js", "var THREE = {};\n");
  mshape::write_file_atomic(three + "/OrbitControls.js", "THREE.OrbitControls = function () {};\n");
  mshape::write_file_atomic(three + "/LICENSE", "The MIT License\n");
  const auto meshes = test_meshes();
  const auto& body = test_body();
  ViewerOptions opt;
  opt.three_dir = three;
  std::string why = "unchanged";
  REQUIRE(mshape::demo::write_viewer(tmp.sub("out"), meshes, body.faces, opt, &why));
  CHECK(why == "unchanged");
  const std::string dir = tmp.sub("out/viewer");
  CHECK(mshape::read_text_file(dir + "/three.min.js") == "var THREE = {};\n");
  CHECK(mshape::read_text_file(dir + "/three.js-LICENSE.txt") == "The MIT License\n");
  CHECK(fs::exists(dir + "/OrbitControls.js"));
  CHECK(fs::file_size(dir + "/viewer.js") > 1000);

  const auto d = read_meshes_js(dir + "/meshes.js");
  CHECK(d.at("format").get<int64_t>() == 1);
  const int64_t nv = int64_t(body.mean.size() / 3);
  CHECK(d.at("num_vertices").get<int64_t>() == nv);
  CHECK(d.at("num_faces").get<int64_t>() == int64_t(body.faces.size() / 3));
  CHECK(decode<int32_t>(d.at("faces").get<std::string>()) == body.faces);
  // Automatic colour-bar top: per name, over both variants (the refined fused
  // shape has none of its own), nice_ceiling of the largest value, 2.4 cm -> 2.5.
  for (size_t i = 0; i < meshes.size(); ++i)
    CHECK(d.at("meshes").at(i).at("vmax_cm").get<double>() == Approx(2.5));
  REQUIRE(d.at("colormap").size() == 5);
  REQUIRE(d.at("meshes").size() == meshes.size());
  for (size_t i = 0; i < meshes.size(); ++i) {
    const auto& m = d.at("meshes").at(i);
    CHECK(m.at("name").get<std::string>() == meshes[i].name);
    CHECK(m.at("variant").get<std::string>() == mshape::demo::variant_name(meshes[i].variant));
    CHECK(decode<float>(m.at("vertices").get<std::string>()) == meshes[i].vertices);  // bit-exact
    if (meshes[i].uncertainty.empty())
      CHECK(m.at("uncertainty").is_null());
    else
      CHECK(decode<float>(m.at("uncertainty").get<std::string>()) == meshes[i].uncertainty);
  }
  // Four 6k-vertex meshes stay well under a megabyte.
  CHECK(fs::file_size(dir + "/meshes.js") < 1000000);

  opt.uncertainty_max_cm = 4;
  REQUIRE(mshape::demo::write_viewer(tmp.sub("out"), meshes, body.faces, opt));
  const auto d4 = read_meshes_js(dir + "/meshes.js");
  for (size_t i = 0; i < meshes.size(); ++i)
    CHECK(d4.at("meshes").at(i).at("vmax_cm").get<double>() == 4);
  // Per name: a name with ten times the uncertainty gets its own scale.
  auto more = meshes;
  for (float& u : more[1].uncertainty) u *= 10;
  for (float& u : more[3].uncertainty) u *= 10;
  opt.uncertainty_max_cm = 0;
  REQUIRE(mshape::demo::write_viewer(tmp.sub("out"), more, body.faces, opt));
  const auto dn = read_meshes_js(dir + "/meshes.js");
  CHECK(dn.at("meshes").at(0).at("vmax_cm").get<double>() == Approx(2.5));
  CHECK(dn.at("meshes").at(1).at("vmax_cm").get<double>() == Approx(25));
  CHECK(dn.at("meshes").at(2).at("vmax_cm").get<double>() == Approx(2.5));
  CHECK(dn.at("meshes").at(3).at("vmax_cm").get<double>() == Approx(25));
}

TEST_CASE("viewer: without three.js nothing is written and the reason says how to fetch it",
          "[viewer]") {
  TempDir tmp("mshape_test_viewer");
  ViewerOptions opt;
  opt.three_dir = tmp.sub("no_three_here");
  std::string why;
  CHECK_FALSE(
      mshape::demo::write_viewer(tmp.sub("out"), test_meshes(), test_body().faces, opt, &why));
  CHECK(why.find(opt.three_dir) != std::string::npos);
  CHECK(why.find("scripts/fetch_three.sh") != std::string::npos);
  CHECK_FALSE(fs::exists(tmp.sub("out/viewer")));
  const std::string html = mshape::demo::viewer_missing_html("a <b> & c");
  CHECK(html.find("a &lt;b&gt; &amp; c") != std::string::npos);
  CHECK(mshape::demo::find_three_dir(opt.three_dir).empty());
  // A folder with only one of the two scripts is not three.js either.
  mshape::write_file_atomic(tmp.sub("half/three.min.js"), "x");
  CHECK(mshape::demo::find_three_dir(tmp.sub("half")).empty());
}

TEST_CASE("viewer: a relative three.js folder is found beside the executable's repository",
          "[viewer]") {
  const std::string repo_three = std::string(MSHAPE_SOURCE_DIR) + "/third_party/three";
  if (!fs::exists(repo_three + "/three.min.js") || !fs::exists(repo_three + "/OrbitControls.js")) {
    WARN("SKIPPED: " << repo_three << " not fetched (bash scripts/fetch_three.sh)");
    return;
  }
  // The test binary is <build>/bin/tests_demo; the build folder is inside the
  // repository in the usual setup (build/), which this case needs.
  const fs::path exe = fs::read_symlink("/proc/self/exe");
  const fs::path src = fs::weakly_canonical(MSHAPE_SOURCE_DIR);
  const auto rel = fs::weakly_canonical(exe).lexically_relative(src);
  if (rel.empty() || *rel.begin() == "..") {
    WARN("SKIPPED: the test binary is not under " << src);
    return;
  }
  TempDir tmp("mshape_test_viewer");
  const fs::path cwd = fs::current_path();
  fs::current_path(tmp.path);  // somewhere with no third_party/
  const std::string found = mshape::demo::find_three_dir("third_party/three");
  fs::current_path(cwd);
  CHECK(fs::weakly_canonical(found) == fs::weakly_canonical(repo_three));
}

TEST_CASE("viewer: bad input is one error naming the mesh", "[viewer]") {
  TempDir tmp("mshape_test_viewer");
  const auto& body = test_body();
  ViewerOptions opt;
  opt.three_dir = tmp.sub("none");  // input is checked before three.js is looked for
  const auto err = [&](std::vector<ViewerMesh> meshes, std::vector<int32_t> faces) {
    return mshape::test::error_of<mshape::Error>(
        [&] { mshape::demo::write_viewer(tmp.sub("out"), meshes, faces, opt); });
  };
  CHECK(err({}, body.faces).find("no mesh") != std::string::npos);
  auto m = test_meshes();
  m[1].vertices.pop_back();
  CHECK(err(m, body.faces).find("'img1 posed' (network)") != std::string::npos);
  m = test_meshes();
  m[2].vertices[7] = std::nanf("");
  CHECK(err(m, body.faces).find("vertex 2 is not finite") != std::string::npos);
  m = test_meshes();
  m[0].uncertainty.resize(3);
  CHECK(err(m, body.faces).find("3 uncertainty values") != std::string::npos);
  m = test_meshes();
  m[1].name = m[0].name;
  CHECK(err(m, body.faces).find("given twice") != std::string::npos);
  auto faces = body.faces;
  faces[5] = int32_t(body.mean.size() / 3);
  CHECK(err(test_meshes(), faces).find("face 1 has vertex index") != std::string::npos);
  opt.uncertainty_max_cm = -1;
  CHECK(err(test_meshes(), body.faces).find("uncertainty_max_cm") != std::string::npos);
}

TEST_CASE(
    "viewer: the page in headless chromium has no console error and draws the mesh, and "
    "the toggle, the list and a drag change the picture",
    "[viewer][browser]") {
  std::string exe;
  TempDir tmp("mshape_test_viewer");
  ViewerOptions opt;
  const std::string out = write_browser_viewer(tmp, &exe, &opt);
  if (out.empty()) return;
  const std::string page = write_page(out);
  // Screenshots for a person to look at: MSHAPE_VIEWER_SHOTS=<folder>.
  const char* shots_env = std::getenv("MSHAPE_VIEWER_SHOTS");
  const std::string shots = shots_env && *shots_env ? shots_env : "";
  if (!shots.empty()) fs::create_directories(shots);
  const auto shot = [&](const char* name) {
    return shots.empty() ? "" : shots + "/" + name + ".png";
  };

  mshape::test::HeadlessBrowser browser(exe, 1000, 800, 60);
  browser.navigate("file://" + page);
  const std::string log = browser.browser_log();
  INFO("console:" << joined(browser.console()) << "\nbrowser log (tail):\n"
                  << log.substr(log.size() > 3000 ? log.size() - 3000 : 0));
  REQUIRE(
      browser.evaluate("window.MSHAPE_VIEWER && window.MSHAPE_VIEWER.ready === true").get<bool>());
  CHECK(browser.evaluate("String(window.MSHAPE_VIEWER.error)").get<std::string>() == "null");
  CHECK(browser.evaluate("THREE.REVISION").get<std::string>() == "147");
  CHECK(browser.evaluate("window.MSHAPE_VIEWER.variant").get<std::string>() == "network");
  CHECK(browser.evaluate("window.MSHAPE_VIEWER.name").get<std::string>() == "fused shape (T-pose)");
  // UI: two variants, two meshes listed, five ticks up to 2.5 cm.
  CHECK(browser.evaluate("document.querySelectorAll('#mshape-viewer-variants input').length")
            .get<int64_t>() == 2);
  CHECK(browser.evaluate("document.querySelectorAll('#mshape-viewer-list button').length")
            .get<int64_t>() == 2);
  CHECK(browser.evaluate("document.getElementById('mshape-viewer-ticks').textContent")
            .get<std::string>() == "0.00.61.31.92.5");
  const auto rect = browser.evaluate(
      "(() => { const r = document.getElementById('mshape-viewer-canvas').getBoundingClientRect();"
      " return {x: r.x, y: r.y, width: r.width, height: r.height}; })()");

  // (1) The network's fused shape, coloured by uncertainty.
  const Picture net = canvas_picture(browser.screenshot(), rect, shot("1_network"));
  INFO("network: " << net.changed << " of " << net.total << " pixels drawn, " << net.coloured
                   << " coloured");
  CHECK(net.changed > net.total / 20);    // the body covers well over 5 % of the canvas
  CHECK(net.coloured > net.changed / 2);  // and is in the colour map's colours

  // (2) Toggle to refined: the same name swaps in, the refined fused shape has
  // no uncertainty (plain colour, legend hidden).
  browser.evaluate(
      "document.querySelector('#mshape-viewer-variants input[value=refined]').click()");
  CHECK(browser.evaluate("window.MSHAPE_VIEWER.variant").get<std::string>() == "refined");
  CHECK(browser.evaluate("window.MSHAPE_VIEWER.name").get<std::string>() == "fused shape (T-pose)");
  CHECK(browser.evaluate("document.getElementById('mshape-viewer-legend').style.visibility")
            .get<std::string>() == "hidden");
  const Picture ref = canvas_picture(browser.screenshot(), rect, shot("2_refined"));
  INFO("refined: " << ref.changed << " drawn, " << ref.coloured << " coloured");
  CHECK(ref.changed > ref.total / 20);
  CHECK(ref.coloured < ref.changed / 50);

  // (3) The other mesh from the list (turned: seen from its side, narrower).
  browser.evaluate("document.querySelectorAll('#mshape-viewer-list button')[1].click()");
  CHECK(browser.evaluate("window.MSHAPE_VIEWER.name").get<std::string>() == "img1 posed");
  const Picture posed = canvas_picture(browser.screenshot(), rect, shot("3_posed"));
  CHECK(posed.changed > posed.total / 50);
  CHECK(posed.changed < ref.changed);
  CHECK(posed.coloured > posed.changed / 2);

  // (4) A drag rotates it (OrbitControls): a quarter turn shows it from the front, wider.
  const double cx = rect.at("x").get<double>() + rect.at("width").get<double>() / 2,
               cy = rect.at("y").get<double>() + rect.at("height").get<double>() / 2;
  browser.drag(cx, cy, cx + 150, cy);
  const Picture turned = canvas_picture(browser.screenshot(), rect, shot("4_dragged"));
  INFO("posed " << posed.changed << ", after the drag " << turned.changed);
  CHECK(std::abs(turned.changed - posed.changed) > posed.changed / 10);

  // (5) Network meshes only (demo --refine=false): no toggle, the same list.
  auto network_only = test_meshes();
  network_only.resize(2);
  const std::string out2 = tmp.sub("out2");
  REQUIRE(mshape::demo::write_viewer(out2, network_only, test_body().faces, opt));
  browser.navigate("file://" + write_page(out2));
  REQUIRE(browser.evaluate("window.MSHAPE_VIEWER.ready === true").get<bool>());
  CHECK(browser.evaluate("document.querySelectorAll('#mshape-viewer-variants input').length")
            .get<int64_t>() == 0);
  CHECK(browser.evaluate("document.getElementById('mshape-viewer-variants').textContent")
            .get<std::string>() == "network meshes");
  CHECK(browser.evaluate("document.querySelectorAll('#mshape-viewer-list button').length")
            .get<int64_t>() == 2);
  const Picture only = canvas_picture(browser.screenshot(), rect, shot("5_network_only"));
  CHECK(only.changed > only.total / 20);
  CHECK(only.coloured > only.changed / 2);

  CHECK(browser.errors().empty());
  if (!browser.errors().empty()) FAIL("console errors:" << joined(browser.errors()));
}

TEST_CASE(
    "viewer: a page whose three.js is missing reports errors and says so (the browser check "
    "is not vacuous)",
    "[viewer][browser]") {
  std::string exe;
  TempDir tmp("mshape_test_viewer");
  ViewerOptions opt;
  const std::string out = write_browser_viewer(tmp, &exe, &opt);
  if (out.empty()) return;
  fs::remove(out + "/viewer/three.min.js");
  const std::string page = write_page(out);
  mshape::test::HeadlessBrowser browser(exe, 800, 600, 60);
  browser.navigate("file://" + page);
  INFO("console:" << joined(browser.console()));
  CHECK(browser.evaluate("window.MSHAPE_VIEWER.ready").get<bool>() == false);
  CHECK(browser.evaluate("document.getElementById('mshape-viewer-message').textContent")
            .get<std::string>()
            .find("three.js did not load") != std::string::npos);
  // Two: the browser's failed load of three.min.js (then OrbitControls.js
  // throws on the missing THREE) and the viewer's own console.error.
  CHECK(browser.errors().size() >= 2);
  bool viewer_said = false;
  for (const auto& e : browser.errors())
    viewer_said = viewer_said || e.find("three.js is missing") != std::string::npos;
  CHECK(viewer_said);
}

// A page the demo wrote, e.g. MSHAPE_VIEWER_PAGE=out/samples/index.html
// build/bin/tests_demo "[.viewer_page]": no console error, and every mesh of
// every variant draws something. Hidden (needs a demo run); no page, no test.
TEST_CASE("viewer: a demo's index.html in headless chromium (MSHAPE_VIEWER_PAGE)",
          "[.viewer_page][browser]") {
  const char* env = std::getenv("MSHAPE_VIEWER_PAGE");
  if (!env || !*env) {
    WARN("SKIPPED: set MSHAPE_VIEWER_PAGE to a demo's index.html");
    return;
  }
  const std::string exe = chromium();
  if (exe.empty()) return;
  const std::string page = fs::absolute(env).string();
  REQUIRE(fs::exists(page));
  const char* shots_env = std::getenv("MSHAPE_VIEWER_SHOTS");
  const std::string shots = shots_env && *shots_env ? shots_env : "";
  if (!shots.empty()) fs::create_directories(shots);
  mshape::test::HeadlessBrowser browser(exe, 1200, 900, 90);
  browser.navigate("file://" + page);
  INFO("console:" << joined(browser.console()));
  REQUIRE(browser.evaluate("!!(window.MSHAPE_VIEWER && window.MSHAPE_VIEWER.ready)").get<bool>());
  browser.evaluate("document.getElementById('mshape-viewer').scrollIntoView()");
  const auto rect = browser.evaluate(
      "(() => { const r = document.getElementById('mshape-viewer-canvas').getBoundingClientRect();"
      " return {x: r.x, y: r.y, width: r.width, height: r.height}; })()");
  const auto list =
      browser.evaluate("MSHAPE_VIEWER_DATA.meshes.map(m => ({name: m.name, variant: m.variant}))");
  REQUIRE(list.size() > 0);
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string name = list.at(i).at("name").get<std::string>(),
                      variant = list.at(i).at("variant").get<std::string>();
    browser.evaluate("MSHAPE_VIEWER.select(" + mshape::io::dump_json(variant) + ", " +
                     mshape::io::dump_json(name) + ")");
    // The toggle shows the selected variant (when there is a toggle).
    CHECK(browser
              .evaluate("(document.querySelector('#mshape-viewer-variants input:checked') || "
                        "{value: MSHAPE_VIEWER.variant}).value")
              .get<std::string>() == variant);
    const Picture p =
        canvas_picture(browser.screenshot(), rect,
                       shots.empty() ? "" : shots + "/page_" + std::to_string(i) + ".png");
    INFO(variant << " / " << name << ": " << p.changed << " of " << p.total << " drawn");
    CHECK(p.changed > p.total / 50);
  }
  CHECK(browser.errors().empty());
  if (!browser.errors().empty()) FAIL("console errors:" << joined(browser.errors()));
}
