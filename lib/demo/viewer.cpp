#include "demo/viewer.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <system_error>
#include <utility>

#include "core/error.h"
#include "core/fs.h"
#include "demo/figures.h"
#include "io/json_file.h"
#include "render/image_io.h"

namespace mshape::demo {

namespace fs = std::filesystem;

namespace {

// The three.js files the viewer needs: (name in the three.js folder, name in
// out_dir/viewer).
const std::pair<const char*, const char*> kThreeFiles[] = {
    {"three.min.js", "three.min.js"},
    {"OrbitControls.js", "OrbitControls.js"},
    {"LICENSE", "three.js-LICENSE.txt"},
};

bool holds_three(const fs::path& dir) {
  std::error_code ec;
  return fs::is_regular_file(dir / "three.min.js", ec) &&
         fs::is_regular_file(dir / "OrbitControls.js", ec);
}

std::string base64(const void* data, size_t size) {
  static const char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* p = static_cast<const unsigned char*>(data);
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < size; i += 3) {
    const uint32_t v = (uint32_t(p[i]) << 16) | (uint32_t(p[i + 1]) << 8) | p[i + 2];
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < size) {
    const uint32_t v = (uint32_t(p[i]) << 16) | (i + 1 < size ? uint32_t(p[i + 1]) << 8 : 0);
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < size ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

// Little-endian bytes of 32-bit values (a no-op copy on little-endian hosts).
template <class T>
std::string base64_le32(const std::vector<T>& values) {
  static_assert(sizeof(T) == 4, "32-bit values only");
  std::vector<unsigned char> bytes(values.size() * 4);
  for (size_t i = 0; i < values.size(); ++i) {
    uint32_t u;
    std::memcpy(&u, &values[i], 4);
    for (int b = 0; b < 4; ++b) bytes[4 * i + b] = static_cast<unsigned char>(u >> (8 * b));
  }
  return base64(bytes.data(), bytes.size());
}

std::string escape_html(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

}  // namespace

namespace {

// The page logic. Classic script (no modules: they do not load from file://),
// ES2017, the THREE global of three.min.js r147.
const char* const kViewerJs =
    R"JS(// mshape demo: the interactive 3D viewer (lib/demo/viewer.h). Needs three.min.js,
// OrbitControls.js and meshes.js loaded before it, and the HTML of viewer_html_block().
(function () {
  'use strict';
  var el = function (id) { return document.getElementById('mshape-viewer-' + id); };
  var root = document.getElementById('mshape-viewer');
  if (!root) return;
  var state = { ready: false, variant: null, name: null, error: null };
  window.MSHAPE_VIEWER = state;
  function fail(text) {
    state.error = text;
    var m = el('message');
    m.textContent = text;
    m.style.display = 'block';
  }
  var D = window.MSHAPE_VIEWER_DATA;
  if (typeof THREE === 'undefined' || typeof THREE.OrbitControls === 'undefined') {
    fail('3D viewer: three.js did not load (viewer/three.min.js, viewer/OrbitControls.js); ' +
         'run bash scripts/fetch_three.sh and rerun the demo.');
    console.error('mshape viewer: three.js is missing');
    return;
  }
  if (!D || D.format !== 1 || !D.meshes || !D.meshes.length) {
    fail('3D viewer: no mesh data (viewer/meshes.js missing or of another format).');
    console.error('mshape viewer: viewer/meshes.js is missing or unreadable');
    return;
  }
  function buffer(b64) {
    var s = atob(b64), n = s.length, u = new Uint8Array(n);
    for (var i = 0; i < n; ++i) u[i] = s.charCodeAt(i);
    return u.buffer;  // little-endian, as the demo wrote it (every browser's byte order)
  }
  var index = new THREE.BufferAttribute(new Uint32Array(buffer(D.faces)), 1);
  var stops = D.colormap;
  function colour(t, out, k) {  // render::colormap: piecewise linear through 5 stops
    if (!(t > 0)) t = 0;
    if (t > 1) t = 1;
    var x = t * 4, i = Math.min(3, Math.floor(x)), a = x - i;
    for (var c = 0; c < 3; ++c) out[k + c] = stops[i][c] * (1 - a) + stops[i + 1][c] * a;
  }
  var canvas = el('canvas'), renderer;
  try {
    renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true });
  } catch (e) {
    fail('3D viewer: WebGL is not available in this browser (' + e.message + ').');
    console.warn('mshape viewer: no WebGL: ' + e.message);
    return;
  }
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setClearColor(0xf4f5f7, 1);
  var scene = new THREE.Scene();
  var camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
  scene.add(new THREE.AmbientLight(0xffffff, 0.45));
  var key = new THREE.DirectionalLight(0xffffff, 0.75);
  key.position.set(0.4, 0.6, 1);
  camera.add(key);  // the light follows the view
  scene.add(camera);
  var controls = new THREE.OrbitControls(camera, canvas);
  var material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  var cache = {}, shown = null;

  function find(variant, name) {
    for (var i = 0; i < D.meshes.length; ++i)
      if (D.meshes[i].variant === variant && D.meshes[i].name === name) return D.meshes[i];
    return null;
  }
  function names(variant) {
    return D.meshes.filter(function (m) { return m.variant === variant; })
                   .map(function (m) { return m.name; });
  }
  function mesh(m) {
    var id = m.variant + '\u0000' + m.name;
    if (cache[id]) return cache[id];
    var g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(buffer(m.vertices)), 3));
    var rgb = new Float32Array(3 * D.num_vertices);
    if (m.uncertainty) {
      var u = new Float32Array(buffer(m.uncertainty));
      for (var v = 0; v < D.num_vertices; ++v) colour(m.vmax_cm > 0 ? 100 * u[v] / m.vmax_cm : 0, rgb, 3 * v);
    } else {
      for (var k = 0; k < rgb.length; k += 3) { rgb[k] = 0.72; rgb[k + 1] = 0.76; rgb[k + 2] = 0.86; }
    }
    g.setAttribute('color', new THREE.BufferAttribute(rgb, 3));
    g.setIndex(index);
    g.computeVertexNormals();
    g.computeBoundingBox();
    g.computeBoundingSphere();
    return (cache[id] = new THREE.Mesh(g, material));
  }
  // Front view (the body faces +z) of every variant of `name` at once, so
  // that swapping variants keeps the camera and nothing leaves the view.
  function frame(name) {
    var box = new THREE.Box3(), c = new THREE.Vector3(), s = new THREE.Vector3();
    D.meshes.forEach(function (m) { if (m.name === name) box.union(mesh(m).geometry.boundingBox); });
    box.getCenter(c);
    box.getSize(s);
    var fit = Math.max(s.y, s.x / camera.aspect) / 2 / Math.tan(camera.fov * Math.PI / 360);
    camera.position.set(c.x, c.y, c.z + 1.15 * fit + s.z / 2);
    camera.near = Math.max(0.01, fit / 100);
    camera.far = 100 * fit + 10;
    camera.updateProjectionMatrix();
    controls.target.copy(c);
    controls.update();
  }
  function render() { renderer.render(scene, camera); }
  function resize() {
    var w = canvas.clientWidth || 560, h = canvas.clientHeight || 640;
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    render();
  }
  function legend(m) {  // 0 at the bottom, the mesh's vmax_cm at the top, 5 ticks
    var on = !!m.uncertainty, vmax = m.vmax_cm, ticks = el('ticks');
    var digits = vmax >= 10 ? 0 : (vmax >= 1 ? 1 : 2);
    ticks.textContent = '';
    for (var t = 0; t <= 4; ++t) {
      var span = document.createElement('span');
      span.textContent = (vmax * t / 4).toFixed(digits);
      ticks.appendChild(span);
    }
    el('legend').style.visibility = on ? 'visible' : 'hidden';
    el('caption').textContent = on ? 'per-vertex uncertainty, cm'
                                   : 'no uncertainty for this mesh (plain colour)';
  }
  function show(variant, name) {
    var m = find(variant, name);
    if (!m) { name = names(variant)[0]; m = find(variant, name); }
    var reframe = !shown || name !== state.name;
    if (shown) scene.remove(shown);
    shown = mesh(m);
    scene.add(shown);
    state.variant = variant;
    state.name = name;
    var radios = el('variants').getElementsByTagName('input');  // also when called as select()
    for (var r = 0; r < radios.length; ++r) radios[r].checked = radios[r].value === variant;
    if (reframe) frame(name);
    legend(m);
    list();
    render();
  }
  function list() {
    var ul = el('list');
    ul.textContent = '';
    names(state.variant).forEach(function (n) {
      var li = document.createElement('li'), b = document.createElement('button');
      b.type = 'button';
      b.textContent = n;
      if (n === state.name) b.className = 'mshape-viewer-on';
      b.addEventListener('click', function () { show(state.variant, n); });
      li.appendChild(b);
      ul.appendChild(li);
    });
  }
  // network / refined toggle, only when both exist.
  var variants = ['network', 'refined'].filter(function (v) { return names(v).length > 0; });
  if (variants.length > 1) {
    variants.forEach(function (v) {
      var label = document.createElement('label'), input = document.createElement('input');
      input.type = 'radio';
      input.name = 'mshape-viewer-variant';
      input.value = v;
      input.checked = v === variants[0];
      input.addEventListener('change', function () { if (input.checked) show(v, state.name); });
      label.appendChild(input);
      label.appendChild(document.createTextNode(' ' + v));
      el('variants').appendChild(label);
    });
  } else {
    el('variants').textContent = variants[0] === 'refined' ? 'refined meshes' : 'network meshes';
  }
  // Colour bar: the same map as the meshes.
  var grad = [];
  for (var i = 0; i <= 4; ++i)
    grad.push('rgb(' + stops[i].map(function (x) { return Math.round(255 * x); }).join(',') +
              ') ' + (25 * i) + '%');
  el('bar').style.background = 'linear-gradient(to top, ' + grad.join(', ') + ')';
  controls.addEventListener('change', render);
  canvas.addEventListener('dblclick', function () { frame(state.name); render(); });
  window.addEventListener('resize', resize);
  resize();  // the canvas's aspect first: frame() needs it
  show(variants[0], names(variants[0])[0]);
  state.select = show;
  state.ready = true;
})();
)JS";

}  // namespace

void ViewerOptions::check() const {
  MSHAPE_CHECK(!three_dir.empty(), "three_dir must not be empty");
  MSHAPE_CHECK(uncertainty_max_cm >= 0 && std::isfinite(uncertainty_max_cm),
               "uncertainty_max_cm must be >= 0 (0 = automatic)");
}

std::string find_three_dir(const std::string& dir) {
  if (dir.empty()) return "";
  const fs::path p(dir);
  if (holds_three(p)) return dir;
  if (p.is_absolute()) return "";
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec || exe.empty()) return "";
  fs::path base = exe.parent_path();
  for (int up = 0; up < 3 && !base.empty(); ++up, base = base.parent_path()) {
    if (holds_three(base / p)) return (base / p).string();
    if (base == base.root_path()) break;
  }
  return "";
}

const char* variant_name(MeshVariant v) {
  return v == MeshVariant::kRefined ? "refined" : "network";
}

bool write_viewer(const std::string& out_dir, const std::vector<ViewerMesh>& meshes,
                  const std::vector<int32_t>& faces, const ViewerOptions& options,
                  std::string* why) {
  options.check();
  // Input first: a caller's mistake is an error whether or not three.js is there.
  MSHAPE_CHECK(!meshes.empty(), "write_viewer: no mesh given");
  const size_t n3 = meshes[0].vertices.size();
  MSHAPE_CHECK(n3 > 0 && n3 % 3 == 0, "write_viewer: mesh '", meshes[0].name, "': ", n3,
               " vertex coordinates, expected a non-zero multiple of 3");
  const int64_t nv = int64_t(n3 / 3);
  MSHAPE_CHECK(!faces.empty() && faces.size() % 3 == 0, "write_viewer: ", faces.size(),
               " face indices, expected a non-zero multiple of 3");
  for (size_t i = 0; i < faces.size(); ++i)
    MSHAPE_CHECK(faces[i] >= 0 && faces[i] < nv, "write_viewer: face ", i / 3, " has vertex index ",
                 faces[i], ", outside 0..", nv - 1);
  std::set<std::pair<std::string, std::string>> seen;
  std::map<std::string, double> max_unc_cm;  // per name, over its variants
  for (const auto& m : meshes) {
    MSHAPE_CHECK(!m.name.empty(), "write_viewer: a mesh has an empty name");
    const std::string variant = variant_name(m.variant);
    MSHAPE_CHECK(seen.insert({variant, m.name}).second, "write_viewer: mesh '", m.name,
                 "' given twice in variant ", variant);
    MSHAPE_CHECK(m.vertices.size() == n3, "write_viewer: mesh '", m.name, "' (", variant,
                 "): ", m.vertices.size() / 3.0, " vertices, expected ", nv, " as the first mesh");
    for (size_t i = 0; i < n3; ++i)
      MSHAPE_CHECK(std::isfinite(m.vertices[i]), "write_viewer: mesh '", m.name, "' (", variant,
                   "): vertex ", i / 3, " is not finite");
    MSHAPE_CHECK(m.uncertainty.empty() || int64_t(m.uncertainty.size()) == nv,
                 "write_viewer: mesh '", m.name, "' (", variant, "): ", m.uncertainty.size(),
                 " uncertainty values, expected ", nv, " or none");
    for (float u : m.uncertainty)
      if (std::isfinite(u)) max_unc_cm[m.name] = std::max(max_unc_cm[m.name], 100.0 * u);
  }

  const std::string three = find_three_dir(options.three_dir);
  if (three.empty()) {
    const std::string msg = str_cat("three.js not found in ", options.three_dir,
                                    " (three.min.js, OrbitControls.js): run `bash "
                                    "scripts/fetch_three.sh` (docs/demo.md, \"3D viewer\")");
    spdlog::warn("3D viewer not written: {}", msg);
    if (why) *why = msg;
    return false;
  }

  // The licence must travel with the copy (fetch_three.sh always writes it).
  std::error_code ec;
  MSHAPE_CHECK(fs::is_regular_file(fs::path(three) / "LICENSE", ec), three,
               "/LICENSE: missing (three.js's MIT licence is copied with it); rerun "
               "`bash scripts/fetch_three.sh`");
  const std::string dir = out_dir + "/viewer";
  for (const auto& f : kThreeFiles) {
    const auto bytes = read_file((fs::path(three) / f.first).string());
    write_file_atomic(dir + "/" + f.second, bytes.data(), bytes.size());
  }

  nlohmann::json data;
  data["format"] = 1;
  data["num_vertices"] = nv;
  data["num_faces"] = int64_t(faces.size() / 3);
  data["faces"] = base64_le32(faces);  // int32 >= 0: the same bytes as uint32
  nlohmann::json stops = nlohmann::json::array();
  for (int i = 0; i <= 4; ++i) {
    const auto c = render::colormap(float(i) / 4.f);
    stops.push_back({double(c[0]), double(c[1]), double(c[2])});
  }
  data["colormap"] = stops;
  nlohmann::json list = nlohmann::json::array();
  for (const auto& m : meshes) {
    nlohmann::json j;
    j["name"] = m.name;
    j["variant"] = variant_name(m.variant);
    const double vmax = options.uncertainty_max_cm > 0 ? options.uncertainty_max_cm
                                                       : nice_ceiling(max_unc_cm[m.name]);
    // A whole number of centimetres is written "5", not "5.0".
    if (vmax == std::floor(vmax) && std::fabs(vmax) < 1e15)
      j["vmax_cm"] = int64_t(vmax);
    else
      j["vmax_cm"] = vmax;
    j["vertices"] = base64_le32(m.vertices);
    j["uncertainty"] = m.uncertainty.empty() ? nlohmann::json(nullptr)
                                             : nlohmann::json(base64_le32(m.uncertainty));
    list.push_back(j);
  }
  data["meshes"] = list;
  const std::string js =
      "// mshape demo: meshes for viewer.js (lib/demo/viewer.h, format 1)\n"
      "window.MSHAPE_VIEWER_DATA = " +
      io::dump_json(data) + ";\n";
  write_file_atomic(dir + "/meshes.js", js);
  write_file_atomic(dir + "/viewer.js", std::string(kViewerJs));
  spdlog::debug("3D viewer: {} mesh(es), {} vertices, meshes.js {:.2f} MB, three.js from {}",
                meshes.size(), nv, js.size() / 1e6, three);
  return true;
}

std::string viewer_html_block() {
  return R"HTML(<div id="mshape-viewer" class="mshape-viewer">
<style>
.mshape-viewer{display:flex;flex-wrap:wrap;gap:16px;align-items:flex-start;margin-bottom:18px}
.mshape-viewer-canvas{width:min(100%,560px);height:640px;border:1px solid #ccc;background:#f4f5f7;touch-action:none;display:block}
.mshape-viewer-side{min-width:220px;max-width:320px;font-size:14px}
.mshape-viewer-variants label{margin-right:12px}
.mshape-viewer-list{list-style:none;padding:0;margin:8px 0}
.mshape-viewer-list button{display:block;width:100%;text-align:left;margin:2px 0;padding:4px 8px;border:1px solid #ccc;background:#fff;cursor:pointer;font:inherit}
.mshape-viewer-list button.mshape-viewer-on{background:#dde6f5;border-color:#7a95c4}
.mshape-viewer-legend{display:flex;gap:6px;align-items:stretch;height:180px;margin:10px 0}
.mshape-viewer-bar{width:18px;border:1px solid #3c3c3c}
.mshape-viewer-ticks{display:flex;flex-direction:column-reverse;justify-content:space-between;font-size:12px}
.mshape-viewer-help{color:#555;font-size:12px}
.mshape-viewer-message{color:#a00000;font-weight:bold}
</style>
<canvas id="mshape-viewer-canvas" class="mshape-viewer-canvas"></canvas>
<div class="mshape-viewer-side">
<div id="mshape-viewer-variants" class="mshape-viewer-variants"></div>
<ul id="mshape-viewer-list" class="mshape-viewer-list"></ul>
<div id="mshape-viewer-legend" class="mshape-viewer-legend"><div id="mshape-viewer-bar" class="mshape-viewer-bar"></div><div id="mshape-viewer-ticks" class="mshape-viewer-ticks"></div></div>
<div id="mshape-viewer-caption">per-vertex uncertainty, cm</div>
<p class="mshape-viewer-help">Drag: rotate. Wheel: zoom. Right-drag: pan. Double-click: reset the view.</p>
<p id="mshape-viewer-message" class="mshape-viewer-message" style="display:none"></p>
</div>
</div>
<script src="viewer/three.min.js"></script>
<script src="viewer/OrbitControls.js"></script>
<script src="viewer/meshes.js"></script>
<script src="viewer/viewer.js"></script>
)HTML";
}

std::string viewer_missing_html(const std::string& why) {
  return "<p class=\"mshape-viewer-missing\"><b>3D viewer not included:</b> " + escape_html(why) +
         ". Then rerun the demo; the meshes are also in the OBJ / PLY files.</p>\n";
}

}  // namespace mshape::demo
