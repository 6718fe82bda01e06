// The rasterizer and the GIF writer (rkhs/base/image.hpp).
#include "rkhs/base/image.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "rkhs/base/error.hpp"

namespace rkhs::base {

Image::Image(int w, int h, Rgb background) : width(w), height(h) {
  if (w < 1 || h < 1 || w > 16384 || h > 16384)
    throw Error("image: " + std::to_string(w) + " x " + std::to_string(h) +
                " pixels (each side must be in [1, 16384])");
  rgb.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3);
  for (std::size_t i = 0; i < rgb.size(); i += 3)
    for (int k = 0; k < 3; ++k)
      rgb[i + static_cast<std::size_t>(k)] = background[static_cast<std::size_t>(k)];
}

Rgb Image::At(int x, int y) const {
  const std::size_t i = (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                         static_cast<std::size_t>(x)) *
                        3;
  return {rgb[i], rgb[i + 1], rgb[i + 2]};
}

void Image::Set(int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= width || y >= height) return;
  const std::size_t i = (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                         static_cast<std::size_t>(x)) *
                        3;
  rgb[i] = c[0];
  rgb[i + 1] = c[1];
  rgb[i + 2] = c[2];
}

namespace {
// Pixels x whose centre x + 0.5 lies in [lo, hi), clipped to the image.
void Span(Image& img, int y, double lo, double hi, Rgb c) {
  if (y < 0 || y >= img.height || !(hi > lo)) return;
  const int x0 = std::max(0, static_cast<int>(std::ceil(lo - 0.5)));
  const int x1 = std::min(img.width - 1, static_cast<int>(std::ceil(hi - 0.5)) - 1);
  for (int x = x0; x <= x1; ++x) img.Set(x, y, c);
}
}  // namespace

void Image::FillConvexPolygon(const std::vector<double>& xs, const std::vector<double>& ys, Rgb c) {
  const std::size_t n = xs.size();
  if (n < 3 || ys.size() != n) throw Error("image: a polygon needs >= 3 vertices (x and y alike)");
  const double ymin = *std::min_element(ys.begin(), ys.end());
  const double ymax = *std::max_element(ys.begin(), ys.end());
  const int r0 = std::max(0, static_cast<int>(std::floor(ymin)));
  const int r1 = std::min(height - 1, static_cast<int>(std::ceil(ymax)));
  for (int y = r0; y <= r1; ++y) {
    const double py = y + 0.5;
    double lo = INFINITY, hi = -INFINITY;
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t j = (i + 1) % n;
      const double ya = ys[i], yb = ys[j];
      if (ya == yb) continue;
      if (py < std::min(ya, yb) || py >= std::max(ya, yb)) continue;
      const double x = xs[i] + (py - ya) * (xs[j] - xs[i]) / (yb - ya);
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
    Span(*this, y, lo, hi, c);
  }
}

void Image::FillCircle(double cx, double cy, double r, Rgb c) {
  if (!(r > 0.0)) return;
  const int r0 = std::max(0, static_cast<int>(std::floor(cy - r)));
  const int r1 = std::min(height - 1, static_cast<int>(std::ceil(cy + r)));
  for (int y = r0; y <= r1; ++y) {
    const double dy = y + 0.5 - cy;
    if (std::abs(dy) > r) continue;
    const double half = std::sqrt(r * r - dy * dy);
    Span(*this, y, cx - half, cx + half, c);
  }
}

void Image::DrawLine(double x0, double y0, double x1, double y1, double thickness, Rgb c) {
  const double dx = x1 - x0, dy = y1 - y0, len = std::hypot(dx, dy);
  if (!(len > 0.0) || !(thickness > 0.0)) return;
  const double nx = -dy / len * thickness / 2, ny = dx / len * thickness / 2;
  FillConvexPolygon({x0 + nx, x1 + nx, x1 - nx, x0 - nx}, {y0 + ny, y1 + ny, y1 - ny, y0 - ny}, c);
}

void Image::FlipVertically() {
  const std::size_t row = static_cast<std::size_t>(width) * 3;
  for (int y = 0; y < height / 2; ++y)
    std::swap_ranges(rgb.begin() + static_cast<std::ptrdiff_t>(y * row),
                     rgb.begin() + static_cast<std::ptrdiff_t>((y + 1) * row),
                     rgb.begin() + static_cast<std::ptrdiff_t>((height - 1 - y) * row));
}

namespace {

void U16(std::string& out, int v) {
  out.push_back(static_cast<char>(v & 0xFF));
  out.push_back(static_cast<char>((v >> 8) & 0xFF));
}

// LZW-compresses `indices` (each < 2^min_code_size) as GIF's image data: code sizes from
// min_code_size + 1 up to 12 bits, a clear code first and whenever the table is full, the end
// code last, bits packed least significant first, in sub-blocks of at most 255 bytes.
std::string Lzw(const std::vector<std::uint8_t>& indices, int min_code_size) {
  const int clear = 1 << min_code_size, end = clear + 1;
  std::string bytes;
  std::uint32_t acc = 0;
  int nbits = 0;
  int size = min_code_size + 1;
  auto emit = [&](int code) {
    acc |= static_cast<std::uint32_t>(code) << nbits;
    nbits += size;
    while (nbits >= 8) {
      bytes.push_back(static_cast<char>(acc & 0xFF));
      acc >>= 8;
      nbits -= 8;
    }
  };
  // The table: (prefix code, next index) -> code.
  std::map<std::pair<int, int>, int> table;
  int next = end + 1;
  emit(clear);
  int prefix = -1;
  for (const std::uint8_t k : indices) {
    if (prefix < 0) {
      prefix = k;
      continue;
    }
    const auto it = table.find({prefix, k});
    if (it != table.end()) {
      prefix = it->second;
      continue;
    }
    emit(prefix);
    if (next < 4096) {
      table[{prefix, k}] = next++;
      // The decoder widens its codes once the table reaches 2^size entries.
      if (next > (1 << size) && size < 12) ++size;
    } else {
      emit(clear);
      table.clear();
      next = end + 1;
      size = min_code_size + 1;
    }
    prefix = k;
  }
  if (prefix >= 0) emit(prefix);
  emit(end);
  if (nbits > 0) bytes.push_back(static_cast<char>(acc & 0xFF));
  std::string out;
  for (std::size_t at = 0; at < bytes.size(); at += 255) {
    const std::size_t n = std::min<std::size_t>(255, bytes.size() - at);
    out.push_back(static_cast<char>(n));
    out.append(bytes, at, n);
  }
  out.push_back('\0');
  return out;
}

}  // namespace

std::string EncodeGif(const std::vector<Image>& frames, const std::vector<Rgb>& palette,
                      int delay_cs) {
  if (frames.empty()) throw Error("gif: no frames");
  if (palette.empty() || palette.size() > 256)
    throw Error("gif: the palette has " + std::to_string(palette.size()) + " colours (1 to 256)");
  if (delay_cs < 0 || delay_cs > 65535)
    throw Error("gif: delay = " + std::to_string(delay_cs) + " cs (0 to 65535)");
  const int w = frames[0].width, h = frames[0].height;
  if (w > 65535 || h > 65535) throw Error("gif: frames larger than 65535 pixels");
  int bits = 1;
  while ((1 << bits) < static_cast<int>(palette.size())) ++bits;
  const int min_code_size = std::max(2, bits);
  std::map<Rgb, std::uint8_t> index;
  for (std::size_t i = 0; i < palette.size(); ++i)
    index.emplace(palette[i], static_cast<std::uint8_t>(i));
  std::string out = "GIF89a";
  U16(out, w);
  U16(out, h);
  // Global colour table of 2^bits entries, colour resolution 8 bits.
  out.push_back(static_cast<char>(0x80 | (7 << 4) | (bits - 1)));
  out.push_back('\0');  // background colour index
  out.push_back('\0');  // pixel aspect ratio
  for (int i = 0; i < (1 << bits); ++i)
    for (int k = 0; k < 3; ++k)
      out.push_back(
          static_cast<char>(i < static_cast<int>(palette.size())
                                ? palette[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)]
                                : 0));
  // NETSCAPE2.0: loop forever.
  out += std::string("\x21\xFF\x0BNETSCAPE2.0\x03\x01\x00\x00\x00", 19);
  std::vector<std::uint8_t> idx(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const Image& img = frames[f];
    if (img.width != w || img.height != h)
      throw Error("gif: frame " + std::to_string(f) + " is " + std::to_string(img.width) + " x " +
                  std::to_string(img.height) + ", frame 0 " + std::to_string(w) + " x " +
                  std::to_string(h));
    for (std::size_t p = 0; p < idx.size(); ++p) {
      const Rgb c = {img.rgb[3 * p], img.rgb[3 * p + 1], img.rgb[3 * p + 2]};
      const auto it = index.find(c);
      if (it == index.end())
        throw Error("gif: frame " + std::to_string(f) + ", pixel (" +
                    std::to_string(p % static_cast<std::size_t>(w)) + ", " +
                    std::to_string(p / static_cast<std::size_t>(w)) +
                    "): a colour outside the palette");
      idx[p] = it->second;
    }
    // Graphic control extension: no disposal, the delay, no transparency.
    out += std::string("\x21\xF9\x04\x04", 4);
    U16(out, delay_cs);
    out.push_back('\0');
    out.push_back('\0');
    // Image descriptor: the whole screen, no local table, not interlaced.
    out.push_back('\x2C');
    U16(out, 0);
    U16(out, 0);
    U16(out, w);
    U16(out, h);
    out.push_back('\0');
    out.push_back(static_cast<char>(min_code_size));
    out += Lzw(idx, min_code_size);
  }
  out.push_back('\x3B');
  return out;
}

}  // namespace rkhs::base
