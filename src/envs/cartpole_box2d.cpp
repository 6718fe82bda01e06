// CartPole-v1 on Box2D 2.4: a cart on a frictionless prismatic joint, a uniform-rod pole on a
// frictionless revolute joint at the cart's centre (docs/environments.md, "What the Box2D
// backends must be").
#include <box2d/box2d.h>

#include <cmath>

#include "box2d_dynamics_impl.hpp"
#include "classic_control_impl.hpp"
#include "rkhs/envs/cartpole.hpp"

namespace rkhs::envs {

namespace {

// The cart's rotational inertia does not enter the dynamics (the prismatic joint locks its
// rotation); a 0.5 m x 0.3 m box keeps the angular constraint well conditioned.
constexpr double kCartWidth = 0.5;
constexpr double kCartHeight = 0.3;

}  // namespace

/// The b2World, the ground and the two bodies (masses set explicitly, no fixtures).
struct CartPoleTask::Box2dWorld : internal::Box2dWorldBase<CartPoleParams> {
  b2Body* cart = nullptr;
  b2Body* pole = nullptr;

  explicit Box2dWorld(const CartPoleParams& p) : Box2dWorldBase(p) {
    cart = AddBody(0.0f, static_cast<float>(p.masscart),
                   static_cast<float>(
                       p.masscart * (kCartWidth * kCartWidth + kCartHeight * kCartHeight) / 12.0));
    // The pole's body origin is its centre of mass, so I is about the centre: m (2 l)^2 / 12.
    pole = AddBody(static_cast<float>(p.length), static_cast<float>(p.masspole),
                   static_cast<float>(p.masspole * (2 * p.length) * (2 * p.length) / 12.0));

    b2PrismaticJointDef slider;
    slider.Initialize(ground, cart, b2Vec2(0.0f, 0.0f), b2Vec2(1.0f, 0.0f));
    world.CreateJoint(&slider);
    b2RevoluteJointDef hinge;
    hinge.Initialize(cart, pole, b2Vec2(0.0f, 0.0f));
    world.CreateJoint(&hinge);
  }

  // Places the bodies exactly on the joints for the reduced state. Box2D angles are
  // counter-clockwise, theta leans toward +x (clockwise): pole angle = -theta.
  void Write(const CartPoleParams& p, const Eigen::Vector4d& s) {
    const double x = s(0), x_dot = s(1), theta = s(2), theta_dot = s(3);
    const double l = p.length;
    cart->SetTransform(b2Vec2(static_cast<float>(x), 0.0f), 0.0f);
    cart->SetLinearVelocity(b2Vec2(static_cast<float>(x_dot), 0.0f));
    cart->SetAngularVelocity(0.0f);
    const double sn = std::sin(theta), cs = std::cos(theta);
    pole->SetTransform(b2Vec2(static_cast<float>(x + l * sn), static_cast<float>(l * cs)),
                       static_cast<float>(-theta));
    pole->SetLinearVelocity(b2Vec2(static_cast<float>(x_dot + l * cs * theta_dot),
                                   static_cast<float>(-l * sn * theta_dot)));
    pole->SetAngularVelocity(static_cast<float>(-theta_dot));
  }

  // The push on the cart's centre during one b2World::Step.
  void Apply(float force) { cart->ApplyForceToCenter(b2Vec2(force, 0.0f), true); }

  State4 Read() const {
    return State4(cart->GetPosition().x, cart->GetLinearVelocity().x, -pole->GetAngle(),
                  -pole->GetAngularVelocity());
  }
};

template class Box2dDynamics<CartPoleTask>;
template class ClassicControl<CartPoleTask, Box2dDynamics<CartPoleTask>>;

}  // namespace rkhs::envs
