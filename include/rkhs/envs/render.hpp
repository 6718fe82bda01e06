// rkhs/envs/render.hpp — pictures of CartPole and Acrobot states as Gymnasium's renderers lay
// them out (docs/environments.md "Rendering"): `render_mode="rgb_array"` in Python and
// `rkhs eval --video`. Drawn with base::Image (aliased, one palette colour per pixel).
//
//   cartpole: 600 x 400, world width 2 x_threshold over the 600 pixels, a 50 x 30 black cart
//     whose top is 100 pixels above the bottom edge, a 10-pixel wide pole (202, 152, 101) of
//     length 2 l scaled, hinged at the cart's axle a quarter of the cart's height above its top
//     and rotated by theta (clockwise positive), a circle of radius 5 (129, 132, 203) at the
//     axle, the black track line at the cart's top; 50 frames per second.
//   acrobot: 500 x 500, scale 500 / (2 (l1 + l2 + 0.2)) around the centre, a black line at
//     height l1 scaled above the centre, each link a bar of width 0.2 (0, 204, 204) from its
//     joint, joints as circles of radius 0.1 (204, 204, 0); 15 frames per second.
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "rkhs/base/image.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs {

/// Whether RenderFrame draws environment `name` (cartpole, acrobot).
bool CanRender(const std::string& name);
/// Gymnasium's metadata render_fps: 50 for cartpole, 15 for acrobot. Throws rkhs::Error for an
/// environment without pictures.
int RenderFps(const std::string& name);
/// Every colour a frame uses (the GIF's palette), white first.
const std::vector<base::Rgb>& RenderPalette();
/// The picture of `state` (the environment's state(): cartpole x, x_dot, theta, theta_dot;
/// acrobot theta1, theta2, dtheta1, dtheta2) with the geometry of `options`' parameters.
/// Throws rkhs::Error naming the environment for one without pictures or a state of another
/// size.
base::Image RenderFrame(const std::string& name, const EnvOptions& options,
                        const Eigen::Ref<const Eigen::VectorXd>& state);

}  // namespace rkhs::envs
