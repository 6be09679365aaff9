#include "envs/box2d/lander_world.h"

#include <cmath>
#include <mutex>

namespace lockstep::envs::box2d {
namespace {

constexpr uint16_t kGroundCategory = 0x0001, kLanderCategory = 0x0010, kLegCategory = 0x0020;

b2Vec2 vec(double x, double y) {
  return {static_cast<float>(x), static_cast<float>(y)};
}

}  // namespace

void LanderWorld::build(const std::array<double, CHUNKS + 1>& heights, double fx, double fy,
                        double gravity) {
  detector_.owner = this;
  world_.reset();  // the old world and its bodies first, then a new one in the same storage
  world_.emplace(vec(0, gravity));
  b2World& world = *world_;
  world.SetContactListener(&detector_);
  game_over_ = false;
  leg_contact_ = {false, false};

  // Terrain: 11 chunk points; the five around the pad at helipad_y; each point
  // smoothed with its neighbours, where height[-1] is Python's last element
  // and the factor is 0.33, not 1/3 (so the pad sits at 0.99 * H/4).
  std::array<double, CHUNKS + 1> height = heights;
  for (int k = CHUNKS / 2 - 2; k <= CHUNKS / 2 + 2; ++k) height[k] = helipad_y;
  std::array<double, CHUNKS> chunk_x;
  for (int k = 0; k < CHUNKS; ++k) {
    chunk_x[k] = W / (CHUNKS - 1) * k;
    const double before = k == 0 ? height[CHUNKS] : height[k - 1];
    smooth_y_[k] = 0.33 * (before + height[k] + height[k + 1]);
  }

  b2BodyDef moon_def;  // static
  b2Body* moon = world.CreateBody(&moon_def);
  {
    // The first edge comes through pybox2d's `shapes=`: the default fixture (friction 0.2).
    b2EdgeShape floor;
    floor.SetTwoSided(vec(0, 0), vec(W, 0));
    b2FixtureDef def;
    def.shape = &floor;
    moon->CreateFixture(&def);
  }
  for (int k = 0; k < CHUNKS - 1; ++k) {
    b2EdgeShape edge;
    edge.SetTwoSided(vec(chunk_x[k], smooth_y_[k]), vec(chunk_x[k + 1], smooth_y_[k + 1]));
    b2FixtureDef def;
    def.shape = &edge;
    def.density = 0;
    def.friction = 0.1f;
    moon->CreateFixture(&def);
  }

  const double initial_y = VIEWPORT_H / SCALE;
  {
    b2BodyDef def;
    def.type = b2_dynamicBody;
    def.position = vec(VIEWPORT_W / SCALE / 2, initial_y);
    def.angle = 0;
    lander_ = world.CreateBody(&def);
    constexpr double kPoly[6][2] = {{-14, 17}, {-17, 0}, {-17, -10}, {17, -10}, {17, 0}, {14, 17}};
    b2Vec2 points[6];
    for (int k = 0; k < 6; ++k) points[k] = vec(kPoly[k][0] / SCALE, kPoly[k][1] / SCALE);
    b2PolygonShape hull;
    hull.Set(points, 6);
    b2FixtureDef fixture;
    fixture.shape = &hull;
    fixture.density = 5.0f;
    fixture.friction = 0.1f;
    fixture.restitution = 0.0f;
    fixture.filter.categoryBits = kLanderCategory;
    fixture.filter.maskBits = kGroundCategory;
    lander_->CreateFixture(&fixture);
    lander_->ApplyForceToCenter(vec(fx, fy), true);
  }

  for (int k = 0; k < 2; ++k) {
    const double i = k == 0 ? -1.0 : 1.0;
    b2BodyDef def;
    def.type = b2_dynamicBody;
    def.position = vec(VIEWPORT_W / SCALE / 2 - i * LEG_AWAY / SCALE, initial_y);
    def.angle = static_cast<float>(i * 0.05);
    b2Body* leg = world.CreateBody(&def);
    b2PolygonShape box;
    box.SetAsBox(static_cast<float>(LEG_W / SCALE), static_cast<float>(LEG_H / SCALE));
    b2FixtureDef fixture;
    fixture.shape = &box;
    fixture.density = 1.0f;
    fixture.restitution = 0.0f;
    fixture.filter.categoryBits = kLegCategory;
    fixture.filter.maskBits = kGroundCategory;
    leg->CreateFixture(&fixture);

    // Both legs start outside their limits (relative angle -+0.05); the limit
    // solver snaps them in during the first steps.
    b2RevoluteJointDef joint;
    joint.bodyA = lander_;
    joint.bodyB = leg;
    joint.localAnchorA = vec(0, 0);
    joint.localAnchorB = vec(i * LEG_AWAY / SCALE, LEG_DOWN / SCALE);
    joint.referenceAngle = 0;
    joint.enableMotor = true;
    joint.enableLimit = true;
    joint.maxMotorTorque = static_cast<float>(LEG_SPRING_TORQUE);
    joint.motorSpeed = static_cast<float>(0.3 * i);  // low enough not to jump back into the sky
    joint.lowerAngle = static_cast<float>(k == 0 ? 0.9 - 0.5 : -0.9);
    joint.upperAngle = static_cast<float>(k == 0 ? 0.9 : -0.9 + 0.5);
    world.CreateJoint(&joint);
    legs_[k] = leg;
  }
}

void LanderWorld::apply_wind(double wind_mag, double torque_mag) {
  lander_->ApplyForceToCenter(vec(wind_mag, 0.0), true);
  lander_->ApplyTorque(static_cast<float>(torque_mag), true);
}

LanderReadout LanderWorld::step(const EngineCommand& e, double d0, double d1) {
  const b2Vec2 position = lander_->GetPosition();
  const double angle = lander_->GetAngle();
  const double tip[2] = {std::sin(angle), std::cos(angle)};
  const double side[2] = {-tip[1], tip[0]};
  if (e.m_power > 0) {
    // 4 moves the exhaust a bit downwards, +-2 for randomness.
    const double ox = tip[0] * (4 / SCALE + 2 * d0) + side[0] * d1;
    const double oy = -tip[1] * (4 / SCALE + 2 * d0) - side[1] * d1;
    lander_->ApplyLinearImpulse(
        vec(-ox * MAIN_ENGINE_POWER * e.m_power, -oy * MAIN_ENGINE_POWER * e.m_power),
        vec(position.x + ox, position.y + oy), true);
  }
  if (e.s_power > 0) {
    const double lever = 3 * d1 + e.direction * SIDE_ENGINE_AWAY / SCALE;
    const double ox = tip[0] * d0 + side[0] * lever;
    const double oy = -tip[1] * d0 - side[1] * lever;
    // 17 in x against SIDE_ENGINE_HEIGHT (14) in y: Gymnasium's, kept.
    lander_->ApplyLinearImpulse(
        vec(-ox * SIDE_ENGINE_POWER * e.s_power, -oy * SIDE_ENGINE_POWER * e.s_power),
        vec(position.x + ox - tip[0] * 17 / SCALE,
            position.y + oy + tip[1] * SIDE_ENGINE_HEIGHT / SCALE),
        true);
  }
  world_->Step(static_cast<float>(1.0 / FPS), kVelocityIterations, kPositionIterations);

  const b2Vec2 pos = lander_->GetPosition();
  const b2Vec2 vel = lander_->GetLinearVelocity();
  LanderReadout r;
  r.state = {(pos.x - VIEWPORT_W / SCALE / 2) / (VIEWPORT_W / SCALE / 2),
             (pos.y - (helipad_y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2),
             vel.x * (VIEWPORT_W / SCALE / 2) / FPS,
             vel.y * (VIEWPORT_H / SCALE / 2) / FPS,
             lander_->GetAngle(),
             20.0 * lander_->GetAngularVelocity() / FPS,
             leg_contact_[0] ? 1.0 : 0.0,
             leg_contact_[1] ? 1.0 : 0.0};
  r.awake = lander_->IsAwake();
  r.game_over = game_over_;
  return r;
}

std::array<float, 6> LanderWorld::lander_pose() const {
  const b2Vec2 p = lander_->GetPosition(), v = lander_->GetLinearVelocity();
  return {p.x, p.y, lander_->GetAngle(), v.x, v.y, lander_->GetAngularVelocity()};
}

void LanderWorld::draw(Scene& scene) const {
  scene.width = static_cast<float>(W);
  scene.height = static_cast<float>(H);
  scene.polygons.clear();
  if (!world_) return;
  scene.polygons.push_back(
      {Scene::kGround, {{0, 0}, {float(W), 0}, {float(W), float(H)}, {0, float(H)}}});
  for (int k = 0; k + 1 < CHUNKS; ++k) {  // Gymnasium's sky_polys: terrain edge up to H
    const float x0 = static_cast<float>(W / (CHUNKS - 1) * k);
    const float x1 = static_cast<float>(W / (CHUNKS - 1) * (k + 1));
    scene.polygons.push_back({Scene::kSky,
                              {{x0, static_cast<float>(smooth_y_[k])},
                               {x1, static_cast<float>(smooth_y_[k + 1])},
                               {x1, static_cast<float>(H)},
                               {x0, static_cast<float>(H)}}});
  }
  for (const b2Body* body : {lander_, legs_[0], legs_[1]})
    for (const b2Fixture* f = body->GetFixtureList(); f; f = f->GetNext()) {
      const auto* shape = static_cast<const b2PolygonShape*>(f->GetShape());
      Scene::Polygon outline{Scene::kBodyEdge, {}}, fill{Scene::kBody, {}};
      const b2Vec2 centre = body->GetWorldCenter();
      for (int v = 0; v < shape->m_count; ++v) {
        const b2Vec2 p = b2Mul(body->GetTransform(), shape->m_vertices[v]);
        outline.points.push_back({p.x, p.y});
        // The fill, shrunk towards the centre by a little: the edge shows.
        const b2Vec2 in = centre + 0.8f * (p - centre);
        fill.points.push_back({in.x, in.y});
      }
      scene.polygons.push_back(std::move(outline));
      scene.polygons.push_back(std::move(fill));
    }
  // The helipad's flags: a pole 50 px high and a pennant, at x1 = 8 and x2 = 12.
  for (const double x :
       {W / (CHUNKS - 1) * (CHUNKS / 2 - 1), W / (CHUNKS - 1) * (CHUNKS / 2 + 1)}) {
    const float px = static_cast<float>(x), y1 = static_cast<float>(helipad_y),
                y2 = static_cast<float>(helipad_y + 50 / SCALE), pole = 1.0f / SCALE;
    scene.polygons.push_back(
        {Scene::kPole, {{px, y1}, {px + pole, y1}, {px + pole, y2}, {px, y2}}});
    scene.polygons.push_back({Scene::kFlag,
                              {{px, y2},
                               {px, y2 - 10 / float(SCALE)},
                               {px + 25 / float(SCALE), y2 - 5 / float(SCALE)}}});
  }
}

void LanderWorld::ContactDetector::BeginContact(b2Contact* contact) {
  const b2Body* a = contact->GetFixtureA()->GetBody();
  const b2Body* b = contact->GetFixtureB()->GetBody();
  if (owner->lander_ == a || owner->lander_ == b) owner->game_over_ = true;
  for (int k = 0; k < 2; ++k)
    if (owner->legs_[k] == a || owner->legs_[k] == b) owner->leg_contact_[k] = true;
}

void LanderWorld::ContactDetector::EndContact(b2Contact* contact) {
  const b2Body* a = contact->GetFixtureA()->GetBody();
  const b2Body* b = contact->GetFixtureB()->GetBody();
  for (int k = 0; k < 2; ++k)
    if (owner->legs_[k] == a || owner->legs_[k] == b) owner->leg_contact_[k] = false;
}

void initialise_box2d_once() {
  static std::once_flag once;
  std::call_once(once, [] {
    // A box dropped onto an edge: its first contact fills Box2D's table.
    b2World world(b2Vec2(0, -10));
    b2BodyDef ground_def;
    b2Body* ground = world.CreateBody(&ground_def);
    b2EdgeShape edge;
    edge.SetTwoSided(b2Vec2(-1, 0), b2Vec2(1, 0));
    ground->CreateFixture(&edge, 0);
    b2BodyDef box_def;
    box_def.type = b2_dynamicBody;
    box_def.position = b2Vec2(0, 0.05f);
    b2Body* box = world.CreateBody(&box_def);
    b2PolygonShape shape;
    shape.SetAsBox(0.1f, 0.1f);
    box->CreateFixture(&shape, 1);
    world.Step(1.0f / 50, 8, 3);
  });
}

}  // namespace lockstep::envs::box2d
