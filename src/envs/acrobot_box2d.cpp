// Acrobot-v1 on Box2D 2.4: two links on revolute joints, Gymnasium's masses and inertias set as
// explicit mass data, the elbow torque applied as equal and opposite body torques.
#include <box2d/box2d.h>

#include <cmath>

#include "internal.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {

using internal::Fail;

/// The b2World, the fixed pivot (ground body) and the two links. No fixtures (no contacts).
/// Body origins are the links' centres of mass; body angles are absolute, counter-clockwise,
/// zero hanging down: link 1's angle is theta1 and link 2's is theta1 + theta2.
struct AcrobotBox2d::World {
  b2World world;
  b2Body* ground = nullptr;
  b2Body* link1 = nullptr;
  b2Body* link2 = nullptr;

  explicit World(const AcrobotParams& p) : world(b2Vec2(0.0f, static_cast<float>(-p.gravity))) {
    world.SetAllowSleeping(false);
    world.SetContinuousPhysics(false);
    b2BodyDef ground_def;
    ground = world.CreateBody(&ground_def);

    b2BodyDef def;
    def.type = b2_dynamicBody;
    def.allowSleep = false;
    def.position.Set(0.0f, static_cast<float>(-p.link_com_pos_1));
    link1 = world.CreateBody(&def);
    def.position.Set(0.0f, static_cast<float>(-p.link_length_1 - p.link_com_pos_2));
    link2 = world.CreateBody(&def);

    // Gymnasium's I1 = I2 = 1 about the centre of mass (a box shape would give m L^2 / 12).
    b2MassData mass;
    mass.center.SetZero();
    mass.I = static_cast<float>(p.link_moi);
    mass.mass = static_cast<float>(p.link_mass_1);
    link1->SetMassData(&mass);
    mass.mass = static_cast<float>(p.link_mass_2);
    link2->SetMassData(&mass);

    b2RevoluteJointDef shoulder;
    shoulder.Initialize(ground, link1, b2Vec2(0.0f, 0.0f));
    world.CreateJoint(&shoulder);
    b2RevoluteJointDef elbow;
    elbow.Initialize(link1, link2, b2Vec2(0.0f, static_cast<float>(-p.link_length_1)));
    world.CreateJoint(&elbow);
  }

  // Places both links exactly on the joints for the reduced state.
  void Write(const AcrobotParams& p, const Eigen::Vector4d& s) {
    const double l1 = p.link_length_1, lc1 = p.link_com_pos_1, lc2 = p.link_com_pos_2;
    const double t1 = s(0), t12 = s(0) + s(1), w1 = s(2), w12 = s(2) + s(3);
    const double s1 = std::sin(t1), c1 = std::cos(t1), s12 = std::sin(t12), c12 = std::cos(t12);
    // Link 1's centre at lc1 (sin t1, -cos t1); its velocity w1 x r = lc1 w1 (cos t1, sin t1).
    link1->SetTransform(b2Vec2(static_cast<float>(lc1 * s1), static_cast<float>(-lc1 * c1)),
                        static_cast<float>(t1));
    link1->SetLinearVelocity(
        b2Vec2(static_cast<float>(lc1 * w1 * c1), static_cast<float>(lc1 * w1 * s1)));
    link1->SetAngularVelocity(static_cast<float>(w1));
    // Link 2's centre: elbow l1 (sin t1, -cos t1) plus lc2 (sin t12, -cos t12).
    link2->SetTransform(
        b2Vec2(static_cast<float>(l1 * s1 + lc2 * s12), static_cast<float>(-l1 * c1 - lc2 * c12)),
        static_cast<float>(t12));
    link2->SetLinearVelocity(b2Vec2(static_cast<float>(l1 * w1 * c1 + lc2 * w12 * c12),
                                    static_cast<float>(l1 * w1 * s1 + lc2 * w12 * s12)));
    link2->SetAngularVelocity(static_cast<float>(w12));
  }

  Eigen::Vector4d Read() const {
    const double a1 = link1->GetAngle(), a2 = link2->GetAngle();
    const double w1 = link1->GetAngularVelocity(), w2 = link2->GetAngularVelocity();
    return Eigen::Vector4d(a1, a2 - a1, w1, w2 - w1);
  }
};

bool AcrobotBox2d::Options::IsValid(std::string* why) const {
  if (!params.IsValid(why)) return false;
  if (substeps < 1) return Fail(why, FieldValue("substeps", substeps) + ": must be >= 1");
  // b2_maxRotation = pi/2 per b2World::Step caps |w| h: keep link 2's largest absolute speed
  // |dtheta1| + |dtheta2| <= max_vel_1 + max_vel_2 below it.
  const double h = params.dt / substeps;
  if ((params.max_vel_1 + params.max_vel_2) * h > b2_maxRotation) {
    return Fail(why, FieldValue("substeps", substeps) +
                         ": too few: (max_vel_1 + max_vel_2) * dt / substeps exceeds Box2D's "
                         "maximum rotation per step (pi/2); use >= 6 for Acrobot-v1");
  }
  if (velocity_iterations < 1) {
    return Fail(why, FieldValue("velocity_iterations", velocity_iterations) + ": must be >= 1");
  }
  if (position_iterations < 0) {
    return Fail(why, FieldValue("position_iterations", position_iterations) + ": must be >= 0");
  }
  return true;
}

AcrobotBox2d::AcrobotBox2d(Options options) : options_(std::move(options)), rng_(base::MakeGenerator(0)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("AcrobotBox2d: " + why);
  spec_ = AcrobotSpec(options_.params, "box2d");
  world_ = std::make_unique<World>(options_.params);
}

AcrobotBox2d::~AcrobotBox2d() = default;

Eigen::VectorXd AcrobotBox2d::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

Eigen::VectorXd AcrobotBox2d::Reset() {
  state_ = internal::AcrobotResetState(options_.params, rng_);
  ready_ = true;
  terminated_ = false;
  return Observation();
}

void AcrobotBox2d::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 4, "state");
  state_ = state;
  ready_ = true;
  terminated_ = false;
}

Eigen::VectorXd AcrobotBox2d::Observation() const {
  Eigen::VectorXd obs(6);
  internal::AcrobotObservation(options_.params, state_, obs);
  return obs;
}

std::unique_ptr<rl::Environment> AcrobotBox2d::Clone() const {
  auto copy = std::make_unique<AcrobotBox2d>(options_);
  copy->rng_ = rng_;
  copy->state_ = state_;
  copy->ready_ = ready_;
  copy->terminated_ = terminated_;
  return copy;
}

rl::StepOutcome AcrobotBox2d::Advance(int action) {
  rl::CheckAction(action, 3);
  if (!ready_) throw Error("acrobot: Step before Reset");
  if (terminated_) throw Error("acrobot: Step after a terminal step; call Reset");
  const AcrobotParams& p = options_.params;
  const float torque = static_cast<float>(internal::AcrobotTorque(p, action, rng_));
  const float h = static_cast<float>(p.dt / options_.substeps);
  world_->Write(p, state_);
  for (int k = 0; k < options_.substeps; ++k) {
    // Joint impulses start from zero at each decision step (no hidden state carried between
    // steps) and are warm-started across its sub-steps.
    world_->world.SetWarmStarting(k > 0);
    // The elbow motor: +tau on link 2, the reaction -tau on link 1 (cleared after every Step).
    if (torque != 0.0f) {
      world_->link2->ApplyTorque(torque, true);
      world_->link1->ApplyTorque(-torque, true);
    }
    world_->world.Step(h, options_.velocity_iterations, options_.position_iterations);
  }
  state_ = world_->Read();
  internal::AcrobotWrapAndClip(p, state_);
  const rl::StepOutcome out = internal::AcrobotOutcome(p, state_);
  terminated_ = out.terminated;
  return out;
}

rl::StepOutcome AcrobotBox2d::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != 6) throw Error(FieldValue("obs size", obs.size()) + ": must be 6");
  const rl::StepOutcome out = Advance(action);
  internal::AcrobotObservation(options_.params, state_, obs);
  return out;
}

}  // namespace rkhs::envs
