// The crop transform and the person-box framing rule (encoding/framing.h).
#include <catch2/catch.hpp>

#include <cstdint>
#include <vector>

#include "encoding/framing.h"

namespace e = mshape::encoding;
using Catch::Matchers::Contains;

TEST_CASE("encoding: square crop maps the box onto the output", "[encoding]") {
  const e::CropTransform t = e::square_crop(300.0, 200.0, 120.0, 256);
  double u, v;
  t.apply(300.0, 200.0, &u, &v);
  CHECK(u == Approx(128.0));
  CHECK(v == Approx(128.0));
  t.apply(240.0, 140.0, &u, &v);  // top-left corner of the box
  CHECK(u == Approx(0.0).margin(1e-9));
  CHECK(v == Approx(0.0).margin(1e-9));
  t.apply(360.0, 260.0, &u, &v);
  CHECK(u == Approx(256.0));
  CHECK(v == Approx(256.0));
  double x, y;
  t.invert(u, v, &x, &y);
  CHECK(x == Approx(360.0));
  CHECK(y == Approx(260.0));
  CHECK_THROWS_WITH(e::square_crop(0, 0, 0, 256), Contains("side must be > 0"));
}

TEST_CASE("encoding: person_box and person_crop follow the front end's rule", "[encoding]") {
  // A 20 x 10 image, person pixels columns 4..7, rows 2..5; one confident
  // keypoint beyond the mask at (9.5, 1.25), one below the score, one outside.
  std::vector<uint8_t> mask(200, 0);
  for (int y = 2; y <= 5; ++y)
    for (int x = 4; x <= 7; ++x) mask[y * 20 + x] = 1;
  float kp[51];
  for (int j = 0; j < 17; ++j) kp[3 * j] = 5.f, kp[3 * j + 1] = 3.f, kp[3 * j + 2] = 1.f;
  kp[0] = 9.5f, kp[1] = 1.25f;
  kp[3] = 15.f, kp[4] = 9.f, kp[5] = 0.1f;  // below the score: ignored
  kp[6] = 25.f, kp[7] = 3.f, kp[8] = 1.f;   // outside the image: ignored
  e::PersonBox b;
  REQUIRE(e::person_box(mask.data(), 20, 10, 20, kp, 0.2, &b));
  CHECK(b.x0 == 4.0);
  CHECK(b.x1 == 9.5);  // the keypoint; the mask alone ends at 8 (pixel 7 covers [7,8))
  CHECK(b.y0 == 1.25);
  CHECK(b.y1 == 6.0);
  const e::CropTransform c = e::person_crop(b, 1.2, 64);
  const double side = 5.5 * 1.2;
  CHECK(c.scale == Approx(64 / side));
  double u, v;
  c.apply(0.5 * (4 + 9.5), 0.5 * (1.25 + 6), &u, &v);  // the box centre -> the crop centre
  CHECK(u == Approx(32));
  CHECK(v == Approx(32));
  // Jitter: side x (bbox_scale + js); the centre moves by the shift in crop pixels.
  const e::CropTransform j = e::person_crop(b, 1.2, 64, 0.2, 3.0, -2.0);
  CHECK(j.scale == Approx(64 / (5.5 * 1.4)));
  j.apply(0.5 * (4 + 9.5), 0.5 * (1.25 + 6), &u, &v);
  CHECK(u == Approx(32 - 3.0));
  CHECK(v == Approx(32 + 2.0));
  std::vector<uint8_t> empty(200, 0);
  CHECK_FALSE(e::person_box(empty.data(), 20, 10, 20, nullptr, 0.2, &b));
}
