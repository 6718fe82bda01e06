// Acrobot-v1 on Box2D 2.4: two links on revolute joints, Gymnasium's masses and inertias set as
// explicit mass data, the elbow torque applied as equal and opposite body torques.
#include <box2d/box2d.h>

#include <cmath>

#include "box2d_dynamics_impl.hpp"
#include "classic_control_impl.hpp"
#include "rkhs/envs/acrobot.hpp"

namespace rkhs::envs {

/// The b2World, the fixed pivot (ground body) and the two links. No fixtures (no contacts).
/// Body origins are the links' centres of mass; body angles are absolute, counter-clockwise,
/// zero hanging down: link 1's angle is theta1 and link 2's is theta1 + theta2.
struct AcrobotTask::Box2dWorld : internal::Box2dWorldBase<AcrobotParams> {
  b2Body* link1 = nullptr;
  b2Body* link2 = nullptr;

  // Gymnasium's I1 = I2 = 1 about the centre of mass (a box shape would give m L^2 / 12).
  explicit Box2dWorld(const AcrobotParams& p) : Box2dWorldBase(p) {
    const float inertia = static_cast<float>(p.link_moi);
    link1 =
        AddBody(static_cast<float>(-p.link_com_pos_1), static_cast<float>(p.link_mass_1), inertia);
    link2 = AddBody(static_cast<float>(-p.link_length_1 - p.link_com_pos_2),
                    static_cast<float>(p.link_mass_2), inertia);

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

  // The elbow motor during one b2World::Step: +tau on link 2, the reaction -tau on link 1.
  void Apply(float torque) {
    if (torque != 0.0f) {
      link2->ApplyTorque(torque, true);
      link1->ApplyTorque(-torque, true);
    }
  }

  State4 Read() const {
    const double a1 = link1->GetAngle(), a2 = link2->GetAngle();
    const double w1 = link1->GetAngularVelocity(), w2 = link2->GetAngularVelocity();
    return State4(a1, a2 - a1, w1, w2 - w1);
  }
};

std::string AcrobotTask::CheckBox2d(const Params& params, int substeps) {
  // b2_maxRotation = pi/2 per b2World::Step caps |w| h: keep link 2's largest absolute speed
  // |dtheta1| + |dtheta2| <= max_vel_1 + max_vel_2 below it.
  const double h = params.dt / substeps;
  if ((params.max_vel_1 + params.max_vel_2) * h > b2_maxRotation) {
    return FieldValue("substeps", substeps) +
           ": too few: (max_vel_1 + max_vel_2) * dt / substeps exceeds Box2D's maximum rotation "
           "per step (pi/2); use >= 6 for Acrobot-v1";
  }
  return {};
}

template class Box2dDynamics<AcrobotTask>;
template class ClassicControl<AcrobotTask, Box2dDynamics<AcrobotTask>>;

}  // namespace rkhs::envs
