// CartPole-v1 on Box2D 2.4: a cart on a frictionless prismatic joint, a uniform-rod pole on a
// frictionless revolute joint at the cart's centre (envs-spec.md "What the Box2D backends must
// be").
#include <box2d/box2d.h>

#include <cmath>

#include "internal.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {

using internal::Fail;

namespace {

// The cart's rotational inertia does not enter the dynamics (the prismatic joint locks its
// rotation); a 0.5 m x 0.3 m box keeps the angular constraint well conditioned.
constexpr double kCartWidth = 0.5;
constexpr double kCartHeight = 0.3;

}  // namespace

/// The b2World and its three bodies. No fixtures: masses are set explicitly, so there is no
/// broad phase and no contact.
struct CartPoleBox2d::World {
  b2World world;
  b2Body* ground = nullptr;
  b2Body* cart = nullptr;
  b2Body* pole = nullptr;

  explicit World(const CartPoleParams& p) : world(b2Vec2(0.0f, static_cast<float>(-p.gravity))) {
    world.SetAllowSleeping(false);  // a pole at rest must not fall asleep
    world.SetContinuousPhysics(false);

    b2BodyDef ground_def;
    ground = world.CreateBody(&ground_def);

    b2BodyDef cart_def;
    cart_def.type = b2_dynamicBody;
    cart_def.allowSleep = false;
    cart = world.CreateBody(&cart_def);
    b2MassData cart_mass;
    cart_mass.mass = static_cast<float>(p.masscart);
    cart_mass.center.SetZero();
    cart_mass.I = static_cast<float>(p.masscart *
                                     (kCartWidth * kCartWidth + kCartHeight * kCartHeight) / 12.0);
    cart->SetMassData(&cart_mass);

    // The pole's body origin is its centre of mass, so I is about the centre: m (2 l)^2 / 12.
    b2BodyDef pole_def;
    pole_def.type = b2_dynamicBody;
    pole_def.allowSleep = false;
    pole_def.position.Set(0.0f, static_cast<float>(p.length));
    pole = world.CreateBody(&pole_def);
    b2MassData pole_mass;
    pole_mass.mass = static_cast<float>(p.masspole);
    pole_mass.center.SetZero();
    pole_mass.I = static_cast<float>(p.masspole * (2 * p.length) * (2 * p.length) / 12.0);
    pole->SetMassData(&pole_mass);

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

  Eigen::Vector4d Read() const {
    return Eigen::Vector4d(cart->GetPosition().x, cart->GetLinearVelocity().x, -pole->GetAngle(),
                           -pole->GetAngularVelocity());
  }
};

bool CartPoleBox2d::Options::IsValid(std::string* why) const {
  if (!params.IsValid(why)) return false;
  if (substeps < 1) return Fail(why, FieldValue("substeps", substeps) + ": must be >= 1");
  if (velocity_iterations < 1) {
    return Fail(why, FieldValue("velocity_iterations", velocity_iterations) + ": must be >= 1");
  }
  if (position_iterations < 0) {
    return Fail(why, FieldValue("position_iterations", position_iterations) + ": must be >= 0");
  }
  return true;
}

CartPoleBox2d::CartPoleBox2d(Options options)
    : options_(std::move(options)), rng_(base::MakeGenerator(0)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("CartPoleBox2d: " + why);
  spec_ = CartPoleSpec(options_.params, "box2d");
  world_ = std::make_unique<World>(options_.params);
}

CartPoleBox2d::~CartPoleBox2d() = default;

Eigen::VectorXd CartPoleBox2d::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

Eigen::VectorXd CartPoleBox2d::Reset() {
  for (int i = 0; i < 4; ++i) {
    state_(i) = base::UniformReal(rng_, options_.params.reset_low, options_.params.reset_high);
  }
  ready_ = true;
  terminated_ = false;
  return Observation();
}

void CartPoleBox2d::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 4, "state");
  state_ = state;
  ready_ = true;
  terminated_ = false;
}

Eigen::VectorXd CartPoleBox2d::Observation() const {
  Eigen::VectorXd obs = state_;
  if (options_.params.float32_observations) obs = obs.unaryExpr(&rl::RoundToFloat32);
  return obs;
}

std::unique_ptr<rl::Environment> CartPoleBox2d::Clone() const {
  auto copy = std::make_unique<CartPoleBox2d>(options_);
  copy->rng_ = rng_;
  copy->state_ = state_;
  copy->ready_ = ready_;
  copy->terminated_ = terminated_;
  return copy;
}

rl::StepOutcome CartPoleBox2d::Advance(int action) {
  rl::CheckAction(action, 2);
  if (!ready_) throw Error("cartpole: Step before Reset");
  if (terminated_) throw Error("cartpole: Step after a terminal step; call Reset");
  const CartPoleParams& p = options_.params;
  const float force = static_cast<float>(action == 1 ? p.force_mag : -p.force_mag);
  const float h = static_cast<float>(p.tau / options_.substeps);
  world_->Write(p, state_);
  for (int k = 0; k < options_.substeps; ++k) {
    // Joint impulses start from zero at each decision step (no hidden state carried between
    // steps) and are warm-started across its sub-steps.
    world_->world.SetWarmStarting(k > 0);
    world_->cart->ApplyForceToCenter(b2Vec2(force, 0.0f), true);  // cleared after every Step
    world_->world.Step(h, options_.velocity_iterations, options_.position_iterations);
  }
  state_ = world_->Read();
  const rl::StepOutcome out = internal::CartPoleOutcome(p, state_);
  terminated_ = out.terminated;
  return out;
}

rl::StepOutcome CartPoleBox2d::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != 4) throw Error(FieldValue("obs size", obs.size()) + ": must be 4");
  const rl::StepOutcome out = Advance(action);
  if (options_.params.float32_observations) {
    obs = state_.unaryExpr(&rl::RoundToFloat32);
  } else {
    obs = state_;
  }
  return out;
}

}  // namespace rkhs::envs
