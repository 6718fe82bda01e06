// rkhs/base/image.hpp — a small RGB rasterizer and an animated-GIF writer: the pictures of
// `render_mode="rgb_array"` and `rkhs eval --video` (docs/environments.md "Rendering").
//
// Drawing is exact and aliased: a pixel (column x, row y) is covered by a shape when its centre
// (x + 0.5, y + 0.5) is inside it, so every pixel holds exactly one of the colours drawn and a
// frame maps losslessly onto a small palette. Coordinates are pixels with y growing downwards
// (row 0 at the top), as the frames are stored.
//
// The GIF is GIF89a: a global colour table of a fixed palette (at most 256 colours), one image
// per frame with a graphic control extension (its delay in centiseconds), the NETSCAPE2.0 loop
// extension, and the pixels LZW-compressed with variable code sizes up to 12 bits (a clear code
// whenever the table is full).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace rkhs::base {

using Rgb = std::array<std::uint8_t, 3>;

/// An RGB image, rows top to bottom, pixels left to right, 3 bytes each.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  ///< height x width x 3

  /// A width x height image filled with `background`. Throws rkhs::Error unless both are in
  /// [1, 16384].
  Image(int width, int height, Rgb background);
  Image() = default;
  Rgb At(int x, int y) const;
  void Set(int x, int y, Rgb c);

  /// The convex polygon with vertices (xs[i], ys[i]) (either orientation, >= 3 vertices).
  void FillConvexPolygon(const std::vector<double>& xs, const std::vector<double>& ys, Rgb c);
  /// The disc of centre (cx, cy) and radius r.
  void FillCircle(double cx, double cy, double r, Rgb c);
  /// The segment from (x0, y0) to (x1, y1) drawn as a rectangle of the given thickness.
  void DrawLine(double x0, double y0, double x1, double y1, double thickness, Rgb c);
  /// Flips the image upside down (a scene drawn with y up becomes one stored top row first).
  void FlipVertically();
};

/// Encodes `frames` (one size, every pixel one of `palette`'s colours, 1 to 256 colours) as an
/// animated GIF89a looping forever, `delay_cs` centiseconds per frame. Throws rkhs::Error on no
/// frames, frames of different sizes or a pixel outside the palette (naming frame and pixel).
std::string EncodeGif(const std::vector<Image>& frames, const std::vector<Rgb>& palette,
                      int delay_cs);

}  // namespace rkhs::base
