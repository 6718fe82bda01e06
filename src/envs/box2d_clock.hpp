// Box2D 2.4's profiling clock, skipped inside the toolkit's world steps (box2d_clock.cpp).
// Private to src/envs.
#pragma once

namespace rkhs::envs::internal {

/// While one lives on a thread, Box2D's profiling timer reads on that thread (b2Timer ->
/// gettimeofday) return at once with time 0 instead of reading the clock. b2World::Step reads
/// the clock about 22 times per call only to fill b2Profile, which the toolkit never reads, and
/// at ~26 ns per read that is ~45% of a Box2D Acrobot step; the physics never sees the values,
/// so trajectories are unchanged bit for bit. Nesting is allowed.
class Box2dClockSkip {
 public:
  Box2dClockSkip();
  ~Box2dClockSkip();
  Box2dClockSkip(const Box2dClockSkip&) = delete;
  Box2dClockSkip& operator=(const Box2dClockSkip&) = delete;

 private:
  bool saved_;
};

/// Whether the guards skip anything in this process: false where Box2D binds gettimeofday to
/// the C library's own (the Python module, loaded with RTLD_LOCAL) or where skipping is switched
/// off by SetBox2dClockSkipping.
bool Box2dClockSkipping();

/// Turns the skipping off (false) or back on for the whole process; returns the previous
/// setting. For tests that compare trajectories with and without it.
bool SetBox2dClockSkipping(bool on);

}  // namespace rkhs::envs::internal
