"""The pymunk world: people's footprints, clutter, walls and the differential-drive robot.

The robot is a dynamic body pulled by a kinematic *control body* through a pivot joint and a
gear joint with ``max_bias = 0`` and a bounded ``max_force`` (pymunk's top-down tank idiom): the
joints act like ground friction, so the robot cannot slide sideways and its wheels cannot push
harder than they grip. People are kinematic bodies moved by their scripted motion; a contact
between the robot and anything is reported through pymunk's collision handlers.

:class:`DiffDrive` holds the robot's speed commands and applies its acceleration limits; it is
pure and tested without a world.

The per-step calls (``drive``, ``move_people``, ``robot_pose``) talk to Chipmunk through
pymunk's own cffi bindings (``pymunk._chipmunk.lib``, the functions pymunk's properties call):
the properties' Python layers (an ``assert`` and a typing ``__setattr__`` on every set) cost
more than the physics itself at two sub-steps per env step. Same calls, same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import pymunk
from pymunk._chipmunk import lib as _cp

from fjoin_env.scene import Obstacle, Scene


class CollisionType(IntEnum):
    ROBOT = 1
    PERSON = 2
    OBSTACLE = 3


@dataclass
class DiffDrive:
    """Differential-drive speed state with acceleration and speed limits."""

    max_speed: float  # [m/s]
    max_reverse_speed: float  # [m/s]
    max_turn_rate: float  # [rad/s]
    max_accel: float  # [m/s^2]
    max_angular_accel: float  # [rad/s^2]
    v: float = 0.0  # [m/s] current forward speed
    w: float = 0.0  # [rad/s] current turn rate

    def command(self, forward: float, turn: float) -> tuple[float, float]:
        """Map normalised commands in [-1, 1] to target speeds [m/s, rad/s]."""
        v = forward * (self.max_speed if forward >= 0.0 else self.max_reverse_speed)
        return v, turn * self.max_turn_rate

    def step(self, v_target: float, w_target: float, dt: float) -> tuple[float, float]:
        """Move the speeds toward the targets within the acceleration limits over ``dt``."""
        dv = self.max_accel * dt
        dw = self.max_angular_accel * dt
        # Clamps as comparisons: cheaper than min()/max() calls in the step loop.
        accel = v_target - self.v
        if accel > dv:
            accel = dv
        elif accel < -dv:
            accel = -dv
        turn = w_target - self.w
        if turn > dw:
            turn = dw
        elif turn < -dw:
            turn = -dw
        self.v += accel
        self.w += turn
        return self.v, self.w

    def reset(self) -> None:
        self.v = 0.0
        self.w = 0.0


class World:
    """A pymunk space holding one scene and the robot."""

    def __init__(
        self, scene: Scene, robot_radius: float, robot_mass: float, person_radius: float
    ) -> None:
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.contacts: set[str] = set()
        self.robot_radius = robot_radius

        self.people: list[pymunk.Body] = []
        for x, y in scene.positions:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = (float(x), float(y))
            shape = pymunk.Circle(body, person_radius)
            shape.collision_type = CollisionType.PERSON
            self.space.add(body, shape)
            self.people.append(body)
        for obstacle in scene.obstacles:
            self.space.add(*_static_shape(self.space, obstacle))

        x, y, yaw = (float(v) for v in scene.robot_start)
        self.robot = pymunk.Body(robot_mass, pymunk.moment_for_circle(robot_mass, 0, robot_radius))
        self.robot.position = (x, y)
        self.robot.angle = yaw
        shape = pymunk.Circle(self.robot, robot_radius)
        shape.collision_type = CollisionType.ROBOT
        shape.friction = 0.5
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.control.position = (x, y)
        self.control.angle = yaw
        pivot = pymunk.PivotJoint(self.control, self.robot, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = 40.0 * robot_mass  # [N] grip of the wheels
        gear = pymunk.GearJoint(self.control, self.robot, 0.0, 1.0)
        # Like the pivot, the gear only matches velocities (max_bias 0): the control body's
        # pose never matters, so it need not be kept on the robot.
        gear.max_bias = 0.0
        gear.max_force = 40.0 * robot_mass
        self.space.add(self.robot, shape, self.control, pivot, gear)

        def touched(what: str):
            def begin(arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
                self.contacts.add(what)

            return begin

        self.space.on_collision(CollisionType.ROBOT, CollisionType.PERSON, begin=touched("person"))
        self.space.on_collision(
            CollisionType.ROBOT, CollisionType.OBSTACLE, begin=touched("obstacle")
        )

        # Chipmunk handles for the per-step calls (see the module docstring).
        self._robot_cp = self.robot._body
        self._control_cp = self.control._body
        self._people_cp = [body._body for body in self.people]
        self._space_cp = self.space._space
        # pymunk's Space.step checks new dynamic bodies' mass once; do it through the wrapper
        # before the loop calls Chipmunk directly.
        self.space.step(0.0)

    def drive(self, v: float, w: float, dt: float, substeps: int) -> None:
        """Drive the robot at forward speed ``v`` [m/s] and turn rate ``w`` [rad/s] for ``dt``."""
        h = dt / substeps
        robot, control, space = self._robot_cp, self._control_cp, self._space_cp
        get_angle, cos, sin = _cp.cpBodyGetAngle, math.cos, math.sin
        a = get_angle(robot)
        _cp.cpBodySetAngularVelocity(control, w)
        half_turn = 0.5 * w * h
        for _ in range(substeps):
            # Along the chord of this sub-step's arc, as a wheel pair rolls.
            _cp.cpBodySetVelocity(control, (v * cos(a + half_turn), v * sin(a + half_turn)))
            _cp.cpSpaceStep(space, h)
            a = get_angle(robot)

    def move_people(self, scene: Scene, indices: list[int]) -> None:
        """Copy the scene's positions of the given people into their bodies."""
        positions, bodies, set_position = scene.positions, self._people_cp, _cp.cpBodySetPosition
        for i in indices:
            set_position(bodies[i], positions[i].tolist())

    def robot_pose(self) -> tuple[float, float, float]:
        p = _cp.cpBodyGetPosition(self._robot_cp)
        return p.x, p.y, _cp.cpBodyGetAngle(self._robot_cp)

    def robot_velocity(self) -> tuple[float, float, float]:
        """World velocity [m/s] and turn rate [rad/s]."""
        vel = self.robot.velocity
        return vel.x, vel.y, self.robot.angular_velocity


def _static_shape(space: pymunk.Space, obstacle: Obstacle) -> tuple:
    body = space.static_body
    cx, cy = obstacle.center
    if obstacle.kind == "plant":
        shape: pymunk.Shape = pymunk.Circle(body, obstacle.size[0], offset=(cx, cy))
    else:
        half_l, half_w = obstacle.size[0] / 2.0, obstacle.size[1] / 2.0
        c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
        corners = [
            (cx + dx * c - dy * s, cy + dx * s + dy * c)
            for dx, dy in (
                (-half_l, -half_w),
                (half_l, -half_w),
                (half_l, half_w),
                (-half_l, half_w),
            )
        ]
        shape = pymunk.Poly(body, corners)
    shape.collision_type = CollisionType.OBSTACLE
    shape.friction = 0.8
    return (shape,)
