// CartPole and Acrobot pictures (rkhs/envs/render.hpp).
#include "rkhs/envs/render.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/cartpole.hpp"

namespace rkhs::envs {
namespace {

constexpr base::Rgb kWhite{255, 255, 255}, kBlack{0, 0, 0}, kPole{202, 152, 101},
    kAxle{129, 132, 203}, kLink{0, 204, 204}, kJoint{204, 204, 0};

// Rotation of (x, y) by angle a (counter-clockwise with y up), then a shift.
void Rotated(const std::vector<double>& xs, const std::vector<double>& ys, double a, double dx,
             double dy, std::vector<double>& ox, std::vector<double>& oy) {
  ox.clear();
  oy.clear();
  for (std::size_t i = 0; i < xs.size(); ++i) {
    ox.push_back(xs[i] * std::cos(a) - ys[i] * std::sin(a) + dx);
    oy.push_back(xs[i] * std::sin(a) + ys[i] * std::cos(a) + dy);
  }
}

// Drawn with y up (row 0 at the bottom), then flipped, as Gymnasium's renderers do.
base::Image DrawCartPole(const CartPoleParams& p, const Eigen::Ref<const Eigen::VectorXd>& s) {
  const int width = 600, height = 400;
  base::Image img(width, height, kWhite);
  const double scale = width / (2 * p.x_threshold);
  const double polewidth = 10.0, polelen = scale * (2 * p.length);
  const double cartwidth = 50.0, cartheight = 30.0;
  const double l = -cartwidth / 2, r = cartwidth / 2, t = cartheight / 2, b = -cartheight / 2;
  const double axleoffset = cartheight / 4.0;
  const double cartx = s[0] * scale + width / 2.0, carty = 100;
  img.FillConvexPolygon({l + cartx, l + cartx, r + cartx, r + cartx},
                        {b + carty, t + carty, t + carty, b + carty}, kBlack);
  std::vector<double> px, py;
  const double pl = -polewidth / 2, pr = polewidth / 2, pt = polelen - polewidth / 2,
               pb = -polewidth / 2;
  Rotated({pl, pl, pr, pr}, {pb, pt, pt, pb}, -s[2], cartx, carty + axleoffset, px, py);
  img.FillConvexPolygon(px, py, kPole);
  img.FillCircle(std::floor(cartx), std::floor(carty + axleoffset), std::floor(polewidth / 2),
                 kAxle);
  img.DrawLine(0, carty, width, carty, 1.0, kBlack);
  img.FlipVertically();
  return img;
}

base::Image DrawAcrobot(const AcrobotParams& p, const Eigen::Ref<const Eigen::VectorXd>& s) {
  const int dim = 500;
  base::Image img(dim, dim, kWhite);
  const double bound = p.link_length_1 + p.link_length_2 + 0.2;
  const double scale = dim / (bound * 2), offset = dim / 2.0;
  // Joints (x, y) with y up: the pivot, then the elbow.
  const double jx[2] = {0.0, p.link_length_1 * std::sin(s[0]) * scale};
  const double jy[2] = {0.0, -p.link_length_1 * std::cos(s[0]) * scale};
  const double thetas[2] = {s[0] - M_PI / 2, s[0] + s[1] - M_PI / 2};
  const double lengths[2] = {p.link_length_1 * scale, p.link_length_2 * scale};
  img.DrawLine(-2.2 * scale + offset, 1 * scale + offset, 2.2 * scale + offset, 1 * scale + offset,
               1.0, kBlack);
  std::vector<double> px, py;
  for (int i = 0; i < 2; ++i) {
    const double x = jx[i] + offset, y = jy[i] + offset;
    const double l = 0, r = lengths[i], t = 0.1 * scale, b = -0.1 * scale;
    Rotated({l, l, r, r}, {b, t, t, b}, thetas[i], x, y, px, py);
    img.FillConvexPolygon(px, py, kLink);
    img.FillCircle(std::floor(x), std::floor(y), std::floor(0.1 * scale), kJoint);
  }
  img.FlipVertically();
  return img;
}

}  // namespace

bool CanRender(const std::string& name) { return name == "cartpole" || name == "acrobot"; }

int RenderFps(const std::string& name) {
  if (name == "cartpole") return 50;
  if (name == "acrobot") return 15;
  throw Error("environment '" + name + "' has no pictures (rendering: cartpole, acrobot)");
}

const std::vector<base::Rgb>& RenderPalette() {
  static const std::vector<base::Rgb> palette = {kWhite, kBlack, kPole, kAxle, kLink, kJoint};
  return palette;
}

base::Image RenderFrame(const std::string& name, const EnvOptions& options,
                        const Eigen::Ref<const Eigen::VectorXd>& state) {
  if (!CanRender(name)) RenderFps(name);  // throws, naming the environment
  if (state.size() != 4 || !state.allFinite())
    throw Error("render '" + name + "': the state has " + std::to_string(state.size()) +
                " entries (4 finite expected)");
  if (name == "cartpole")
    return DrawCartPole(ReadParameters<CartPoleParameters>(options.parameters), state);
  return DrawAcrobot(ReadParameters<AcrobotParameters>(options.parameters), state);
}

}  // namespace rkhs::envs
