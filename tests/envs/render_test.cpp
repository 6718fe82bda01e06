// The pictures of CartPole and Acrobot (envs::RenderFrame) and the GIF writer
// (base::EncodeGif), checked against Gymnasium's layout at pixels computed by hand, and the GIF
// decoded by an independent decoder written here from the GIF89a specification.
#include <gtest/gtest.h>

#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/image.hpp"
#include "rkhs/envs/render.hpp"

namespace render_test {
using rkhs::base::Image;
using rkhs::base::Rgb;
constexpr Rgb kWhite{255, 255, 255}, kBlack{0, 0, 0}, kPole{202, 152, 101}, kAxle{129, 132, 203},
    kLink{0, 204, 204}, kJoint{204, 204, 0};

// ---- an independent GIF decoder: frames as palette-resolved RGB, and each frame's delay ----
struct Decoded {
  int width = 0, height = 0;
  std::vector<Image> frames;
  std::vector<int> delays;
  bool loops = false;
};

Decoded DecodeGif(const std::string& g) {
  Decoded d;
  std::size_t at = 0;
  auto byte = [&]() -> int {
    if (at >= g.size()) throw std::runtime_error("truncated");
    return static_cast<unsigned char>(g[at++]);
  };
  auto u16 = [&] {
    const int lo = byte();
    return lo | (byte() << 8);
  };
  if (g.substr(0, 6) != "GIF89a") throw std::runtime_error("no GIF89a header");
  at = 6;
  d.width = u16();
  d.height = u16();
  const int packed = byte();
  byte();
  byte();
  std::vector<Rgb> table;
  if (packed & 0x80)
    for (int i = 0; i < (2 << (packed & 7)); ++i) {
      const auto r = static_cast<std::uint8_t>(byte()), gg = static_cast<std::uint8_t>(byte()),
                 b = static_cast<std::uint8_t>(byte());
      table.push_back({r, gg, b});
    }
  int delay = 0;
  for (;;) {
    const int tag = byte();
    if (tag == 0x3B) break;
    if (tag == 0x21) {
      const int label = byte();
      std::string block;
      for (int n = byte(); n != 0; n = byte())
        for (int i = 0; i < n; ++i) block.push_back(static_cast<char>(byte()));
      if (label == 0xF9)
        delay = static_cast<unsigned char>(block[1]) | (static_cast<unsigned char>(block[2]) << 8);
      if (label == 0xFF && block.rfind("NETSCAPE2.0", 0) == 0) d.loops = true;
      continue;
    }
    if (tag != 0x2C) throw std::runtime_error("unknown block");
    u16();
    u16();
    const int w = u16(), h = u16();
    if (byte() & 0x80) throw std::runtime_error("local tables not expected");
    const int min = byte();
    std::string data;
    for (int n = byte(); n != 0; n = byte())
      for (int i = 0; i < n; ++i) data.push_back(static_cast<char>(byte()));
    // LZW: codes LSB first; the table grows after each code but the first after a clear.
    const int clear = 1 << min, end = clear + 1;
    std::vector<std::vector<int>> dict;
    auto reset = [&] {
      dict.clear();
      for (int i = 0; i < clear + 2; ++i) dict.push_back({i});
    };
    reset();
    int size = min + 1;
    std::size_t bit = 0;
    std::vector<int> out, prev;
    for (;;) {
      int code = 0;
      for (int k = 0; k < size; ++k, ++bit)
        if ((static_cast<unsigned char>(data.at(bit / 8)) >> (bit % 8)) & 1) code |= 1 << k;
      if (code == clear) {
        reset();
        size = min + 1;
        prev.clear();
        continue;
      }
      if (code == end) break;
      std::vector<int> entry;
      if (code < static_cast<int>(dict.size())) {
        entry = dict[static_cast<std::size_t>(code)];
      } else if (code == static_cast<int>(dict.size()) && !prev.empty()) {
        entry = prev;
        entry.push_back(prev[0]);
      } else {
        throw std::runtime_error("bad code");
      }
      out.insert(out.end(), entry.begin(), entry.end());
      if (!prev.empty() && dict.size() < 4096) {
        std::vector<int> add = prev;
        add.push_back(entry[0]);
        dict.push_back(add);
        if (dict.size() == (1u << size) && size < 12) ++size;
      }
      prev = entry;
    }
    if (out.size() != static_cast<std::size_t>(w) * static_cast<std::size_t>(h))
      throw std::runtime_error("pixel count");
    Image img(w, h, kWhite);
    for (std::size_t p = 0; p < out.size(); ++p)
      img.Set(static_cast<int>(p % static_cast<std::size_t>(w)),
              static_cast<int>(p / static_cast<std::size_t>(w)),
              table.at(static_cast<std::size_t>(out[p])));
    d.frames.push_back(img);
    d.delays.push_back(delay);
  }
  return d;
}

// CartPole at x = 0 and x = 1.2 (theta = 0): scale 600 / 4.8 = 125 px/m, the cart's top 100
// px above the bottom edge (row 299 from the top is the top of the cart's rows 285..314 after
// the flip), the pole 2 l = 1 m = 125 px up from the axle at 107.5 px, the track at row 300.
TEST(Render, CartPoleLayoutIsGymnasiums) {
  rkhs::envs::EnvOptions o;
  Eigen::VectorXd s(4);
  s << 0.0, 0.0, 0.0, 0.0;
  const Image a = rkhs::envs::RenderFrame("cartpole", o, s);
  EXPECT_EQ(a.width, 600);
  EXPECT_EQ(a.height, 400);
  EXPECT_EQ(a.At(285, 290), kBlack);  // the cart
  EXPECT_EQ(a.At(275, 290), kBlack);  // its left edge: columns 275..324
  EXPECT_EQ(a.At(274, 290), kWhite);
  EXPECT_EQ(a.At(300, 249), kPole);  // the pole, 150 px above the bottom
  EXPECT_EQ(a.At(300, 173), kPole);  // its tip at 227.5 px: rows 173.. from the top
  EXPECT_EQ(a.At(300, 172), kWhite);
  EXPECT_EQ(a.At(300, 292), kAxle);  // the axle at 107.5 px: rows 288..297
  EXPECT_EQ(a.At(10, 300), kBlack);  // the track
  EXPECT_EQ(a.At(10, 290), kWhite);
  s[0] = 1.2;
  s[2] = 0.3;  // the pole leans right (clockwise) by 0.3 rad
  const Image b = rkhs::envs::RenderFrame("cartpole", o, s);
  EXPECT_EQ(b.At(430, 290), kBlack);  // the cart, centred at 1.2 * 125 + 300 = 450
  EXPECT_EQ(b.At(450, 292), kAxle);
  EXPECT_EQ(b.At(300, 290), kWhite);
  // 100 px along the pole from the axle: (450 + 100 sin 0.3, 107.5 + 100 cos 0.3) = (479.6, 203.0)
  EXPECT_EQ(b.At(479, 399 - 203), kPole);
  EXPECT_EQ(b.At(450, 399 - 203), kWhite);
}

// Acrobot hanging down, then with the first link horizontal: scale 500 / 4.4 px/m about the
// centre (250, 250), the black line at l1 = 1 m above the centre.
TEST(Render, AcrobotLayoutIsGymnasiums) {
  rkhs::envs::EnvOptions o;
  Eigen::VectorXd s = Eigen::VectorXd::Zero(4);
  const Image a = rkhs::envs::RenderFrame("acrobot", o, s);
  EXPECT_EQ(a.width, 500);
  EXPECT_EQ(a.height, 500);
  EXPECT_EQ(a.At(250, 250), kJoint);  // the pivot
  EXPECT_EQ(a.At(250, 300), kLink);   // link 1 hangs down to 363.6 px (row 136 up)
  EXPECT_EQ(a.At(250, 450), kLink);   // link 2 down to 477.3
  EXPECT_EQ(a.At(250, 490), kWhite);
  EXPECT_EQ(a.At(250, 363), kJoint);  // the elbow
  EXPECT_EQ(a.At(50, 136), kBlack);   // the line at 250 + 113.6 px
  EXPECT_EQ(a.At(240, 300), kLink);   // link width 0.2 m = 22.7 px: 238.6..261.4
  EXPECT_EQ(a.At(236, 300), kWhite);
  s[0] = M_PI / 2;  // link 1 points right (x = l1 sin theta1)
  const Image b = rkhs::envs::RenderFrame("acrobot", o, s);
  EXPECT_EQ(b.At(320, 249), kLink);
  EXPECT_EQ(b.At(250, 300), kWhite);
}

TEST(Render, RefusesOtherEnvironmentsAndStates) {
  rkhs::envs::EnvOptions o;
  EXPECT_THROW(rkhs::envs::RenderFrame("bandit", o, Eigen::VectorXd::Zero(4)), rkhs::Error);
  EXPECT_THROW(rkhs::envs::RenderFrame("cartpole", o, Eigen::VectorXd::Zero(3)), rkhs::Error);
  EXPECT_EQ(rkhs::envs::RenderFps("cartpole"), 50);
  EXPECT_EQ(rkhs::envs::RenderFps("acrobot"), 15);
}

// Frames of random palette pixels (LZW's worst case: the table fills and is cleared many times)
// and of the scenes decode back to the same pixels, with the delay and the loop extension.
TEST(Gif, DecodesBackToTheFramesItEncoded) {
  const std::vector<Rgb>& palette = rkhs::envs::RenderPalette();
  std::mt19937_64 rng(7);
  std::vector<Image> frames;
  for (int f = 0; f < 3; ++f) {
    Image img(97, 61, kWhite);
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x) img.Set(x, y, palette[rng() % palette.size()]);
    frames.push_back(img);
  }
  Eigen::VectorXd s(4);
  s << 0.5, 0.0, -0.2, 0.0;
  frames.push_back(rkhs::envs::RenderFrame("cartpole", {}, s));
  // A frame of another size is refused, naming it; so is a colour outside the palette.
  EXPECT_THROW(rkhs::base::EncodeGif(frames, palette, 2), rkhs::Error);
  frames.pop_back();
  const Decoded d = DecodeGif(rkhs::base::EncodeGif(frames, palette, 7));
  ASSERT_EQ(d.frames.size(), frames.size());
  EXPECT_EQ(d.width, 97);
  EXPECT_EQ(d.height, 61);
  EXPECT_TRUE(d.loops);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    EXPECT_EQ(d.delays[f], 7);
    EXPECT_EQ(d.frames[f].rgb, frames[f].rgb) << "frame " << f;
  }
  const Image scene = rkhs::envs::RenderFrame("cartpole", {}, s);
  const Decoded one = DecodeGif(rkhs::base::EncodeGif({scene}, palette, 2));
  ASSERT_EQ(one.frames.size(), 1u);
  EXPECT_EQ(one.frames[0].rgb, scene.rgb);
  Image odd(4, 4, {1, 2, 3});
  EXPECT_THROW(rkhs::base::EncodeGif({odd}, palette, 2), rkhs::Error);
}

}  // namespace render_test
