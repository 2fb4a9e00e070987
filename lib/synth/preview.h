#pragma once
// Pictures of synthetic samples, for checking the generator by eye.
//
// One tile per sample (upscaled to at least 256 px): silhouette grey, body
// pixels removed by occlusions dark blue, occluder rectangles outlined in
// yellow; the 17 heatmaps (input side, so noise and L/R swaps show) as a
// coloured overlay — the person's LEFT joints in cyan/blue, RIGHT joints in
// orange/red, face centre (nose) green; target joints marked with a dot when
// visible (ω = 1) and a cross when invisible, in the same side colours;
// a caption with the sample index, crop mode (c = crop, X = extreme crop) and
// which augmentations fired (B box, H half image, P<n> parts removed, R<n>
// joints removed, S<n> pairs swapped).

#include <cstdint>
#include <string>
#include <vector>

#include "synth/generator.h"

namespace mshape::synth {

// RGB tile [size*size*3] for one record; size = max(256, resolution) rounded
// to a multiple of the resolution.
std::vector<uint8_t> preview_tile(const SampleRecord& rec, int* size);

// Writes a grid of tiles (cols columns) as PNG to `path`.
void write_preview_grid(const std::vector<SampleRecord>& recs, const std::string& path,
                        int cols = 4);

}  // namespace mshape::synth
