#pragma once
// The interactive 3D viewer of the demo's index.html (issue #15, point 3):
// the fused T-pose shape and every posed mesh, coloured by per-vertex
// uncertainty, rotatable and zoomable, with a toggle between the network's
// and the refined meshes. It works offline, from a folder opened as file://
// with no server: three.js (three@0.147.0 from npm, MIT; scripts/fetch_three.sh)
// and the mesh data are classic scripts, never fetch()/XHR or ES modules.
//
//   write_viewer(out_dir, meshes, faces, options, &why)   -> out_dir/viewer/
//   viewer_html_block()        the HTML to put in out_dir/index.html
//   viewer_missing_html(why)   what to put there instead when it returned false
//
// Files written (each atomically, core/fs.h), all under out_dir/viewer/:
//   three.min.js, OrbitControls.js   copied from the three.js folder
//   three.js-LICENSE.txt             three.js's MIT licence (it must travel with the copy)
//   meshes.js                        window.MSHAPE_VIEWER_DATA = {...}: faces once,
//                                    per mesh name, variant, vertices, uncertainty
//   viewer.js                        the page logic (THREE.WebGLRenderer, OrbitControls)
//
// meshes.js format (format: 1), arrays as base64 of little-endian binary:
//   faces: uint32 [F,3]; meshes[i].vertices: float32 [V,3] (metres, body frame,
//   y up); meshes[i].uncertainty: float32 [V] metres, or null (plain colour);
//   meshes[i].vmax_cm: its colour bar's top, the same for every variant of a
//   name (so the toggle compares like with like) but per name (a posed mesh's
//   hands can be 20x as uncertain as the fused shape: one scale for all would
//   leave the fused shape one flat colour); colormap: the five stops of
//   render::colormap at t = 0, 0.25, ..., 1 (the PNGs' colour map, which is
//   piecewise linear through them, so the page's colours are the pictures'
//   colours). About 150 kB per 6890-vertex mesh and 220 kB of faces.
//
// The page (viewer.js): one mesh shown at a time, chosen in a list of the
// names of the current variant; a "network / refined" toggle when both
// variants exist (the same name in the other variant replaces the shown mesh,
// the camera stays, so the two can be compared); drag to rotate, wheel to
// zoom, right-drag to pan (THREE.OrbitControls); the mesh's colour bar in cm. When
// three.js or WebGL is missing the page says so in the viewer's place.
// Nothing is logged to the browser console unless something is wrong. For
// tests and automation the page sets window.MSHAPE_VIEWER = {ready, variant,
// name, error, select(variant, name)} (tests/demo/test_viewer.cpp).

#include <cstdint>
#include <string>
#include <vector>

#include "core/options.h"

namespace mshape::demo {

// Which answer a mesh shows; meshes of one name in both variants swap.
enum class MeshVariant { kNetwork, kRefined };
const char* variant_name(MeshVariant v);  // "network" / "refined" (the page's names)

struct ViewerMesh {
  std::string name;             // shown in the mesh list, e.g. "fused shape (T-pose)", "img1 posed"
  MeshVariant variant = MeshVariant::kNetwork;
  std::vector<float> vertices;  // [V,3] float32, metres, body frame (y up), all finite
  std::vector<float> uncertainty;  // [V] metres per vertex; empty = plain colour
};

struct ViewerOptions {
  // The folder scripts/fetch_three.sh fills (three.min.js, OrbitControls.js,
  // LICENSE). A relative path is looked up as find_three_dir() says.
  std::string three_dir = "third_party/three";
  double uncertainty_max_cm = 0;  // colour-bar top for all meshes; 0 = automatic, per
                                  // name: nice_ceiling of the largest uncertainty of
                                  // the meshes of that name (both variants), as each
                                  // PNG picks its own
  void visit(OptionsVisitor& v) {
    v.field("three_dir", three_dir);
    v.field("uncertainty_max_cm", uncertainty_max_cm);
  }
  void check() const;
};

// Where the three.js folder is: `dir` itself if it is absolute or holds
// three.min.js relative to the working folder (the rule of the demo's other
// default paths: data/checkpoints/default.pt, data/models/detectors); else,
// for a relative `dir`, the first of <e>/dir, <e>/../dir, <e>/../../dir that
// holds it, <e> being the running executable's folder (/proc/self/exe), so
// build/bin/demo started from elsewhere still finds the repository's
// third_party/three. "" when none has three.min.js and OrbitControls.js.
std::string find_three_dir(const std::string& dir);

// Writes out_dir/viewer/ (above). Returns false, writes nothing and logs one
// warning (spdlog) when three.js is not found: then *why (if given) is one
// line naming the folder and the command that fetches it, e.g.
//   "three.js not found in third_party/three: run `bash scripts/fetch_three.sh`"
// and the caller writes viewer_missing_html(why) instead of the viewer.
// faces: [F,3] int32 vertex indices, shared by every mesh. Throws
// mshape::Error (one line naming the mesh) for inconsistent input: no mesh,
// vertex counts that differ or are not a multiple of 3, an uncertainty of
// the wrong length, a non-finite vertex, a face index out of range, an empty
// name, or a name repeated within a variant; and for an unwritable out_dir.
bool write_viewer(const std::string& out_dir, const std::vector<ViewerMesh>& meshes,
                  const std::vector<int32_t>& faces, const ViewerOptions& options,
                  std::string* why = nullptr);

// The HTML block for index.html next to out_dir/viewer/ (a <div> with the
// canvas, the mesh list, the network / refined toggle and the colour bar, its
// <style>, and the four <script src="viewer/..."> tags). Self-contained: put
// it anywhere in <body>; its ids and classes start with "mshape-viewer".
std::string viewer_html_block();

// The paragraph to show instead when write_viewer returned false: the reason
// (HTML-escaped) and how to get the viewer.
std::string viewer_missing_html(const std::string& why);

}  // namespace mshape::demo
