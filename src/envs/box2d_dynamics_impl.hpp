// The definition of Box2dDynamics (classic_control.hpp). Private to src/envs: it includes Box2D.
//
// A task's Box2dWorld (derived from internal::Box2dWorldBase<Params>, which holds the
// parameters it was built from, for copies, and the b2World) provides
//   explicit Box2dWorld(const Params&)          builds the bodies and joints
//   void Write(const Params&, const State4&)    places the bodies exactly on the joints
//   void Apply(float control)                   the control of one b2World::Step (forces and
//                                               torques are cleared after every Step)
//   State4 Read() const                         the reduced state back from the bodies
// and the task a static CheckBox2d(params, substeps) returning "" or what is wrong.
#pragma once

#include <box2d/box2d.h>

#include <memory>
#include <string>

#include "box2d_clock.hpp"
#include "rkhs/envs/classic_control.hpp"

namespace rkhs::envs {

namespace internal {

/// What every task's Box2dWorld starts from: the parameters, a world with gravity (0, -gravity)
/// in which no body sleeps and continuous physics is off, its fixed ground body (created first),
/// and AddBody for the dynamic bodies.
template <typename Params>
struct Box2dWorldBase {
  Params params;
  b2World world;
  b2Body* ground = nullptr;

  explicit Box2dWorldBase(const Params& p)
      : params(p), world(b2Vec2(0.0f, static_cast<float>(-p.gravity))) {
    world.SetAllowSleeping(false);  // a body at rest must not fall asleep
    world.SetContinuousPhysics(false);
    b2BodyDef ground_def;
    ground = world.CreateBody(&ground_def);
  }

  /// A dynamic body that never sleeps, its origin at (0, y), with explicit mass data (centre at
  /// the origin, rotational inertia about it): no fixtures, so no broad phase and no contact.
  b2Body* AddBody(float y, float mass, float inertia) {
    b2BodyDef def;
    def.type = b2_dynamicBody;
    def.allowSleep = false;
    def.position.Set(0.0f, y);
    b2Body* body = world.CreateBody(&def);
    b2MassData data;
    data.mass = mass;
    data.center.SetZero();
    data.I = inertia;
    body->SetMassData(&data);
    return body;
  }
};

}  // namespace internal

template <typename Task>
Box2dDynamics<Task>::Box2dDynamics(const typename Task::Params& params, const Options&)
    : world_(std::make_unique<typename Task::Box2dWorld>(params)) {}

template <typename Task>
Box2dDynamics<Task>::Box2dDynamics(const Box2dDynamics& other)
    : world_(std::make_unique<typename Task::Box2dWorld>(other.world_->params)) {}

template <typename Task>
Box2dDynamics<Task>& Box2dDynamics<Task>::operator=(const Box2dDynamics& other) {
  if (this != &other) world_ = std::make_unique<typename Task::Box2dWorld>(other.world_->params);
  return *this;
}

template <typename Task>
Box2dDynamics<Task>::Box2dDynamics(Box2dDynamics&&) noexcept = default;
template <typename Task>
Box2dDynamics<Task>& Box2dDynamics<Task>::operator=(Box2dDynamics&&) noexcept = default;
template <typename Task>
Box2dDynamics<Task>::~Box2dDynamics() = default;

template <typename Task>
std::string Box2dDynamics<Task>::Check(const typename Task::Params& params,
                                       const Options& options) {
  return Task::CheckBox2d(params, options.substeps);
}

template <typename Task>
void Box2dDynamics<Task>::Integrate(const typename Task::Params& p, const Options& options,
                                    State4& state, double control) {
  const float u = static_cast<float>(control);
  const float h = static_cast<float>(Task::TimeStep(p) / options.substeps);
  const internal::Box2dClockSkip no_profile_clock;  // b2Profile's clock reads (box2d_clock.hpp)
  world_->Write(p, state);
  for (int k = 0; k < options.substeps; ++k) {
    // Joint impulses start from zero at each decision step (no hidden state carried between
    // steps) and are warm-started across its sub-steps.
    world_->world.SetWarmStarting(k > 0);
    world_->Apply(u);
    world_->world.Step(h, options.velocity_iterations, options.position_iterations);
  }
  state = world_->Read();
}

}  // namespace rkhs::envs
