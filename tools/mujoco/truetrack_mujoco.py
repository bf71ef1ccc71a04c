#!/usr/bin/env python3
"""ORYX 2.0 in MuJoCo: an independent rigid-body simulation of the rover,
as an LCM node that drives `truetrack run` unchanged.

The model is built here, from `config/rover-oryx2.toml` (a geometry file
of its own, not the controller's): a chassis on a free joint, two rockers
on hinges whose angles a joint equality keeps opposite (the averaging
differential), four cylinder wheels at their true lateral positions on
hinges with velocity servos and torque limits (the drives' velocity loop:
its P term, or with --drive-loop pi its P and I),
and the ground as a height field. Contact, friction, pose and slip are
MuJoCo's; the only thing taken from the project is the terrain profile, as
data (`truetrack sim --scenario NAME --export-terrain FILE`).

Controllers:
  off      every wheel at v_d (no daemon)
  oracle   each wheel at v_d times the true path length per metre of its
           centre over the coming step (no daemon): the floor for any
           estimator that commands speeds
  daemon   lockstep with `truetrack run` over LCM: the node publishes
           ROVER_DRIVE, ROVER_ROCKER, ROVER_WHEEL_STATE (the wheel joints'
           surface speeds; with --wheel-speeds progress each wheel centre's
           progress along its path, as a wheel that never slips would read
           it) and then ROVER_IMU
           with the simulated time in `utime`, waits for the ROVER_WHEEL_CMD
           whose `source_utime` is that sample's, and applies it for the next
           control period. Deterministic, and faster than real time.

Prints the figures as JSON (as `truetrack sim --json`, plus per-wheel slip
and the tractive energy).
"""

import argparse
import collections
import json
import math
import os
import sys
import time
import tomllib

import mujoco
import numpy as np

WHEELS = ("fl", "fr", "rl", "rr")

# The node's sensor realism options, as `truetrack-sim`'s `Realism` names
# them.
REALISM = ("imu_noise_deg", "imu_bias_deg", "imu_lowpass_s", "imu_latency_s",
           "imu_noise_corr_s", "imu_bias_walk_deg", "rocker_bits", "delay_steps",
           "wheel_speed_noise_mps", "gyro", "gyro_noise_dps", "gyro_bias_dps",
           "gyro_bias_walk_dps")


def wrap(a):
    """An angle in (-pi, pi], rad."""
    return math.atan2(math.sin(a), math.cos(a))


def load_rover(path):
    with open(path, "rb") as f:
        return tomllib.load(f)


def load_terrain(path, speed=None, duration=None):
    """A profile from `truetrack sim --export-terrain` (a JSON header line,
    then `x_m,left_m,right_m`), or a plain CSV with that header (then the
    run is at `speed`, 0.13 m/s, for `duration`, until the front wheels
    are 0.5 m from the profile's end; the rover starts at x = 0)."""
    with open(path) as f:
        first = f.readline()
        if first.startswith("#"):
            header = json.loads(first.lstrip("# "))
            f.readline()
        else:
            if first.strip().replace(" ", "") != "x_m,left_m,right_m":
                raise SystemExit(f"{path}: expected the header x_m,left_m,right_m")
            header = None
        rows = np.loadtxt(f, delimiter=",", ndmin=2)
    xs = rows[:, 0]
    if len(xs) < 2 or np.any(np.diff(xs) <= 0):
        raise SystemExit(f"{path}: x_m must increase")
    if header is None:
        v = speed or 0.13
        header = {"scenario": os.path.basename(path), "forward_mps": v, "yaw_rate": 0.0,
                  # The rover starts at x = 0: until its front wheels are
                  # 0.5 m from the profile's end.
                  "duration_s": duration or max(0.0, (xs[-1] - 0.33 - 0.5) / v),
                  "control_hz": 20}
    if speed is not None:
        header["forward_mps"] = speed
    if duration is not None:
        header["duration_s"] = duration
    if xs[1] - xs[0] > 0.0021:
        # Resample on the 2 mm grid the centre path and the boxes expect.
        fine = np.arange(xs[0], xs[-1], 0.002)
        return header, fine, np.interp(fine, xs, rows[:, 1]), np.interp(fine, xs, rows[:, 2])
    return header, xs, rows[:, 1], rows[:, 2]


def mjcf(rv, friction, timestep, ground):
    """The model, as MJCF text."""
    r = rv["rover"]
    d = rv["drive"]
    arm, phi = r["arm_m"], math.radians(r["arm_angle_deg"])
    wx, wz = arm * math.cos(phi), -arm * math.sin(phi)
    py = r["pivot_spacing_m"] / 2
    wy = r["wheel_track_m"] / 2
    rad, half_w = r["wheel_radius_m"], r["wheel_width_m"] / 2
    # Start with the wheels resting on level ground.
    z0 = rad - wz + 0.002
    cx, cy, cz = r["chassis_size_m"]
    m = r["chassis_mass_kg"]
    ixx, iyy, izz = (m / 12 * (b * b + c * c) for b, c in ((cy, cz), (cx, cz), (cx, cy)))
    mw, mr = r["wheel_mass_kg"], r["rocker_mass_kg"]
    tmax = d["max_torque_nm"]
    iw_axle = 0.5 * mw * rad * rad
    iw_cross = mw * (3 * rad * rad + 4 * half_w * half_w) / 12
    asset, ground_geoms = ground

    def wheel(side, fore, y):
        name = f"{'f' if fore > 0 else 'r'}{side}"
        return f"""
        <body name="wheel_{name}" pos="{fore * wx:.5f} {y:.5f} {wz:.5f}">
          <joint name="wheel_{name}" type="hinge" axis="0 1 0" damping="0.01"
                 actuatorfrcrange="-{tmax} {tmax}"/>
          <inertial pos="0 0 0" mass="{mw}" diaginertia="{iw_cross:.6f} {iw_axle:.6f} {iw_cross:.6f}"/>
          <geom name="wheel_{name}" type="cylinder" size="{rad} {half_w}" euler="90 0 0"
                friction="{friction} 0.005 0.0001" condim="3"/>
        </body>"""

    def rocker(side, y_pivot, y_wheel):
        return f"""
      <body name="rocker_{side}" pos="0 {y_pivot:.5f} 0">
        <joint name="rocker_{side}" type="hinge" axis="0 -1 0" range="-40 40" limited="true"/>
        <inertial pos="0 0 {wz / 2:.4f}" mass="{mr}" diaginertia="0.05 0.05 0.005"/>
        {wheel(side, 1, y_wheel)}
        {wheel(side, -1, y_wheel)}
      </body>"""

    return f"""
<mujoco model="oryx2">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast" gravity="0 0 -9.81"/>
  <asset>{asset}</asset>
  <worldbody>
    {ground_geoms}
    <body name="chassis" pos="0 0 {z0:.5f}">
      <freejoint name="chassis"/>
      <inertial pos="0 0 0" mass="{m}" diaginertia="{ixx:.4f} {iyy:.4f} {izz:.4f}"/>
      <geom name="chassis" type="box" size="{cx / 2} {cy / 2} {cz / 2}" contype="0" conaffinity="0"/>
      {rocker("l", py, -(py - wy))}
      {rocker("r", -py, py - wy)}
    </body>
  </worldbody>
  <equality>
    <joint name="differential" joint1="rocker_l" joint2="rocker_r" polycoef="0 -1 0 0 0"/>
  </equality>
  <actuator>
    {"".join(f'<velocity name="{w}" joint="wheel_{w}" kv="{d["servo_gain_nm_per_rad_s"]}" '
             f'forcerange="-{d["max_torque_nm"]} {d["max_torque_nm"]}"/>' for w in WHEELS)}
    {"".join(f'<motor name="{w}_integral" joint="wheel_{w}" '
             f'ctrlrange="-{d["max_torque_nm"]} {d["max_torque_nm"]}"/>' for w in WHEELS)}
  </actuator>
</mujoco>"""


def segments(xs, zs, tol=0.0005):
    """The profile as a polyline within `tol` (m) of every sample
    (Douglas-Peucker): its vertices, as indices."""
    keep = {0, len(xs) - 1}
    stack = [(0, len(xs) - 1)]
    while stack:
        a, b = stack.pop()
        if b <= a + 1:
            continue
        t = (xs[a + 1:b] - xs[a]) / (xs[b] - xs[a])
        line = zs[a] + t * (zs[b] - zs[a])
        err = np.abs(zs[a + 1:b] - line)
        k = int(np.argmax(err))
        if err[k] > tol:
            m = a + 1 + k
            keep.add(m)
            stack += [(a, m), (m, b)]
    return sorted(keep)


def ground_boxes(xs, left, right, friction, thickness=0.05):
    """The ground as one box per segment of each side's profile, its top
    face on the segment: exact corners for piecewise-linear terrain."""
    out = []
    for side, zs, y in (("l", left, 0.5), ("r", right, -0.5)):
        idx = segments(xs, zs)
        for n, (a, b) in enumerate(zip(idx[:-1], idx[1:])):
            xa, za, xb, zb = xs[a], zs[a], xs[b], zs[b]
            length = math.hypot(xb - xa, zb - za)
            ang = math.atan2(zb - za, xb - xa)
            # Centre below the segment's middle, along its normal.
            nx, nz = -math.sin(ang), math.cos(ang)
            cx = (xa + xb) / 2 - nx * thickness
            cz = (za + zb) / 2 - nz * thickness
            out.append(
                f'<geom name="ground_{side}{n}" type="box" size="{length / 2:.5f} 0.5 {thickness}" '
                f'pos="{cx:.5f} {y} {cz:.5f}" euler="0 {-math.degrees(ang):.5f} 0" '
                f'friction="{friction} 0.005 0.0001" condim="3"/>'
            )
    return "\n    ".join(out)


def centre_path(xs, ground, radius):
    """Height of a rolling wheel's centre over `ground` (every x of `xs`):
    the highest point of circles of `radius` resting on the profile."""
    dx = xs[1] - xs[0]
    k = int(math.ceil(radius / dx))
    offs = np.arange(-k, k + 1) * dx
    lift = np.sqrt(np.maximum(radius * radius - offs * offs, 0.0))
    padded = np.pad(ground, k, mode="edge")
    c = np.full_like(ground, -np.inf)
    for j, o in enumerate(lift):
        c = np.maximum(c, padded[j:j + len(ground)] + o)
    return c


class Rover:
    def __init__(self, rv, terrain, friction, timestep, dx_field=0.01, ground="boxes",
                 drive_loop="p", integral_time_s=None):
        self.rv = rv
        header, xs, left, right = terrain
        self.header = header
        # The profile's centre path (for the oracle) on its own 2 mm grid;
        # the height field every `dx_field` m along the track and 10 cm
        # across: a cylinder meets every cell under it, and finer cells
        # cost contacts without changing a run (see --convergence).
        self.xs = xs
        self.radius = rv["rover"]["wheel_radius_m"]
        self.path = {
            "l": centre_path(xs, left, self.radius),
            "r": centre_path(xs, right, self.radius),
        }
        if ground == "boxes":
            model = mjcf(rv, friction, timestep, ("", ground_boxes(xs, left, right, friction)))
            self.model = mujoco.MjModel.from_xml_string(model)
        else:
            step = max(1, int(round(dx_field / (xs[1] - xs[0]))))
            hx, hl, hr = xs[::step], left[::step], right[::step]
            y_half, nrow = 1.0, 21
            zmin = min(hl.min(), hr.min(), 0.0)
            elev = max(hl.max(), hr.max(), 0.0) - zmin + 0.01
            asset = (f'<hfield name="ground" nrow="{nrow}" ncol="{len(hx)}" '
                     f'size="{(hx[-1] - hx[0]) / 2:.4f} {y_half} {elev:.4f} 0.1"/>')
            geom = (f'<geom name="ground" type="hfield" hfield="ground" '
                    f'pos="{(hx[0] + hx[-1]) / 2:.4f} 0 {zmin:.5f}" '
                    f'friction="{friction} 0.005 0.0001" condim="3"/>')
            self.model = mujoco.MjModel.from_xml_string(mjcf(rv, friction, timestep, (asset, geom)))
            ys = np.linspace(-y_half, y_half, nrow)
            data = np.where(ys[:, None] > 0, hl[None, :], hr[None, :])
            self.model.hfield_data[:] = ((data - zmin) / elev).ravel()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.chassis = m.body("chassis").id
        self.wheel_body = [m.body(f"wheel_{w}").id for w in WHEELS]
        self.wheel_dof = [m.jnt_dofadr[m.joint(f"wheel_{w}").id] for w in WHEELS]
        self.rocker_q = m.jnt_qposadr[m.joint("rocker_r").id]
        self.t = 0.0
        # The drives' speed regulator: the velocity servos are its P term;
        # with "pi" (the EPOS2's, whose object 0x60F9 holds a P and an I
        # gain) the motors carry its I term, each wheel's error integrated
        # at kv / Ti, clamped to the torque limit and held while the
        # joint's torque is at that limit (anti-windup); "p" leaves the
        # servos alone, and a loaded wheel then runs below its command by
        # its torque over kv.
        d = rv["drive"]
        self.drive_loop = drive_loop
        self.integral_time_s = (d["servo_integral_time_s"] if integral_time_s is None
                                else integral_time_s)
        if not self.integral_time_s > 0.0:
            raise ValueError(f"the speed regulator's integral time must be above 0 s, not "
                             f"{self.integral_time_s}")
        self.ki = d["servo_gain_nm_per_rad_s"] / self.integral_time_s
        self.tmax = d["max_torque_nm"]
        self.integral = [0.0] * 4

    def step(self, w_cmd):
        """One physics step holding wheel joint speeds `w_cmd` (rad/s)."""
        data = self.data
        if self.drive_loop == "pi":
            h = self.model.opt.timestep
            for i, dof in enumerate(self.wheel_dof):
                e = w_cmd[i] - float(data.qvel[dof])
                tau = float(data.qfrc_actuator[dof])
                if abs(tau) < self.tmax or (tau > 0) != (e > 0):
                    v = self.integral[i] + self.ki * e * h
                    self.integral[i] = min(self.tmax, max(-self.tmax, v))
                data.ctrl[4 + i] = self.integral[i]
        mujoco.mj_step(self.model, data)

    def settle(self, seconds=1.0):
        self.data.ctrl[:] = 0.0
        n = int(seconds / self.model.opt.timestep)
        for _ in range(n):
            self.step((0.0, 0.0, 0.0, 0.0))

    def attitude(self):
        """ZYX Euler angles of the chassis, REP-103 signs (roll: left side
        up; pitch: nose down; yaw: counter-clockwise), rad."""
        w, x, y, z = self.data.xquat[self.chassis]
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return roll, pitch, yaw

    def body_rates(self):
        """The chassis' angular velocity in its own axes (x forward, y
        left, z up), rad/s: what a gyro on it measures, from MuJoCo's
        state (not from differencing the attitude)."""
        res = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY,
                                 self.chassis, res, 1)
        return [float(res[0]), float(res[1]), float(res[2])]

    def rocker(self):
        """The right rocker's angle, positive raising the front-right wheel
        (rocker_t's convention), rad."""
        return float(self.data.qpos[self.rocker_q])

    def wheel_speeds(self):
        """Wheel surface speeds from the joints, m/s."""
        return [float(self.data.qvel[d]) * self.radius for d in self.wheel_dof]

    def wheel_centres(self):
        return [self.data.xpos[b].copy() for b in self.wheel_body]

    def base(self, v, yaw_rate):
        """The wheels' speeds for v_d and a yaw rate, m/s: the yaw rate
        spread over `drive.skid_track_m` (as the controller's base speeds:
        its track times the ICR expansion)."""
        half = 0.5 * yaw_rate * self.rv["drive"]["skid_track_m"]
        return [v + (half if w[1] == "r" else -half) for w in WHEELS]

    def oracle(self, v, yaw_rate, dt):
        """Each wheel's base speed times its centre's path length per
        metre along the heading, over the coming step. The ground is a
        profile along world x under each half-plane (left y > 0, right
        y < 0), so along a heading `yaw` the slope is dz/dx · cos(yaw)."""
        _, _, yaw = self.attitude()
        c = math.cos(yaw)
        out = []
        for i, (w, u) in enumerate(zip(WHEELS, self.base(v, yaw_rate))):
            x = self.data.xpos[self.wheel_body[i]][0]
            path = self.path["l" if w[1] == "l" else "r"]
            run = u * dt
            s = np.linspace(0.0, run, 9)
            za = np.interp(x + s * c, self.xs, path)
            length = np.sum(np.hypot(np.diff(s), np.diff(za)))
            out.append(u * length / abs(run) if abs(run) > 1e-12 else u)
        return out

    def run(self, command, dt, imu=None):
        """Hold wheel speeds `command` (m/s) for `dt` s of physics; returns
        the tractive work of the period, J (motoring, and absolute). An
        `imu` that needs the attitude between samples observes it every
        millisecond of physics."""
        w_cmd = [c / self.radius for c in command]
        self.data.ctrl[:4] = w_cmd
        n = int(round(dt / self.model.opt.timestep))
        h = self.model.opt.timestep
        every = max(1, int(round(0.001 / h))) if imu is not None and imu.continuous else 0
        work = absw = 0.0
        for k in range(n):
            self.step(w_cmd)
            p = np.array([self.data.qfrc_actuator[d] * self.data.qvel[d] for d in self.wheel_dof])
            work += float(np.sum(np.maximum(p, 0.0))) * h
            absw += float(np.sum(np.abs(p))) * h
            if every and (k + 1) % every == 0:
                imu.observe(self.t + (k + 1) * h, every * h, *self.attitude())
        self.t += n * h
        return work, absw


class Imu:
    """The IMU's errors, applied in the node as `truetrack-sim` defines
    them (`Realism`): an AHRS low-pass on roll and pitch (first-order,
    `tau` s), latency (`latency` s), white or first-order Gauss-Markov
    noise of RMS `sigma`, and a constant bias plus a random walk. Times
    in s, angles in rad."""

    def __init__(self, args, rng, t, roll, pitch, yaw):
        self.rng = rng
        self.tau = args.imu_lowpass_s
        self.latency = args.imu_latency_s
        self.sigma = math.radians(args.imu_noise_deg)
        self.corr = args.imu_noise_corr_s
        self.walk = math.radians(args.imu_bias_walk_deg)
        self.bias = [math.radians(b) for b in args.imu_bias_deg]
        self.continuous = self.tau > 0 or self.latency > 0 or self.walk > 0
        self.out = [roll, pitch, yaw]
        self.history = collections.deque([(t, roll, pitch, yaw)])
        self.noise = [0.0, 0.0]
        self.noise_t = None

    def observe(self, t, h, roll, pitch, yaw):
        """The true attitude at `t`, `h` s after the last."""
        k = 1.0 - math.exp(-h / self.tau) if self.tau > 0 else 1.0
        self.out[0] += k * (roll - self.out[0])
        self.out[1] += k * (pitch - self.out[1])
        self.out[2] = yaw
        if self.walk > 0:
            for j in range(2):
                self.bias[j] += self.walk * math.sqrt(h) * self.rng.standard_normal()
        if self.latency > 0:
            self.history.append((t, *self.out))

    def sample(self, t, roll, pitch, yaw):
        """What the IMU reports at `t`, given the true attitude then."""
        if not self.continuous:
            self.out = [roll, pitch, yaw]
        r, p, y = self.out
        if self.latency > 0:
            when = t - self.latency
            while len(self.history) > 1 and self.history[1][0] <= when:
                self.history.popleft()
            a = self.history[0]
            if len(self.history) > 1:
                b = self.history[1]
                u = min(1.0, max(0.0, (when - a[0]) / (b[0] - a[0])))
                r, p, y = (a[j] + (b[j] - a[j]) * u for j in (1, 2, 3))
            else:
                r, p, y = a[1:]
        fresh = [self.sigma * self.rng.standard_normal() for _ in range(2)]
        a = math.exp(-(t - self.noise_t) / self.corr) if self.corr > 0 and self.noise_t is not None \
            else 0.0
        self.noise = [a * self.noise[j] + math.sqrt(1 - a * a) * fresh[j] for j in range(2)]
        self.noise_t = t
        return r + self.bias[0] + self.noise[0], p + self.bias[1] + self.noise[1], y


class Gyro:
    """The gyro's errors, as `truetrack-sim` defines them (`Realism`):
    white noise of RMS `sigma` on each body rate and a bias that starts at
    `bias` and walks. Rates in rad/s."""

    def __init__(self, args, rng):
        self.rng = rng
        self.sigma = math.radians(args.gyro_noise_dps)
        self.bias = [math.radians(b) for b in args.gyro_bias_dps]
        self.walk = math.radians(args.gyro_bias_walk_dps)
        self.t = None

    def sample(self, t, rates):
        if self.walk > 0 and self.t is not None:
            step = self.walk * math.sqrt(max(0.0, t - self.t))
            self.bias = [b + step * self.rng.standard_normal() for b in self.bias]
        self.t = t
        return [r + b + self.sigma * self.rng.standard_normal()
                for r, b in zip(rates, self.bias)]


def lcm_types(repo):
    sys.path.insert(0, os.path.join(repo, "target", "lcmtypes", "python"))
    from truetrack import drive_cmd_t, imu_t, rocker_t, wheel_cmd_t, wheel_state_t

    return drive_cmd_t, imu_t, rocker_t, wheel_cmd_t, wheel_state_t


class Daemon:
    """Lockstep with `truetrack run` over LCM."""

    def __init__(self, repo, url):
        import lcm

        (self.drive_t, self.imu_t, self.rocker_t, self.cmd_t, self.state_t) = lcm_types(repo)
        sys.path.insert(0, os.path.join(repo, "target", "lcmtypes", "python"))
        from truetrack import ff_status_t, gyro_t

        self.status_t = ff_status_t
        self.gyro_t = gyro_t
        self.lc = lcm.LCM(url) if url else lcm.LCM()
        self.want = None
        self.got = None
        self.heights = None
        self.lc.subscribe("ROVER_WHEEL_CMD", self._on_cmd)
        self.lc.subscribe("ROVER_FF_STATUS", self._on_status)

    def _on_status(self, _channel, data):
        m = self.status_t.decode(data)
        if self.want is not None and m.utime == self.want:
            self.heights = list(m.kinematic_height)

    def _on_cmd(self, _channel, data):
        m = self.cmd_t.decode(data)
        if self.want is not None and m.source_utime == self.want:
            self.got = list(m.velocity)

    def step(self, utime, v, yaw_rate, roll, pitch, yaw, rocker, speeds, rates=None,
             timeout_s=5.0):
        d = self.drive_t()
        d.utime, d.forward_velocity, d.yaw_rate = utime, v, yaw_rate
        self.lc.publish("ROVER_DRIVE", d.encode())
        r = self.rocker_t()
        r.utime, r.angle = utime, rocker
        self.lc.publish("ROVER_ROCKER", r.encode())
        s = self.state_t()
        s.utime = utime
        s.velocity = speeds
        s.current = [0.0] * 4
        s.position = [0] * 4
        s.statusword = [0x0237] * 4
        self.lc.publish("ROVER_WHEEL_STATE", s.encode())
        self.want, self.got, self.heights = utime, None, None
        if rates is not None:
            # Before the IMU sample it belongs to: the daemon steps on that.
            g = self.gyro_t()
            g.utime, (g.rate_x, g.rate_y, g.rate_z) = utime, rates
            self.lc.publish("ROVER_GYRO", g.encode())
        m = self.imu_t()
        m.utime, m.roll, m.pitch, m.yaw = utime, roll, pitch, yaw
        self.lc.publish("ROVER_IMU", m.encode())
        until = time.monotonic() + timeout_s
        while self.got is None:
            if time.monotonic() > until:
                raise SystemExit(
                    f"no ROVER_WHEEL_CMD for the sample at utime {utime} within {timeout_s} s: "
                    "is `truetrack run` up on this LCM URL (with trigger.max_rate_hz above the "
                    "lockstep rate)?"
                )
            self.lc.handle_timeout(50)
        # Its status follows (`rt.status_delay_us` later): the heights the
        # daemon computed.
        until = time.monotonic() + 0.5
        while self.heights is None and time.monotonic() < until:
            self.lc.handle_timeout(10)
        return self.got


def flat_reference(rv, terrain, friction, args, steps, dt):
    """The path the rover drives with the base speeds on level ground: its
    heading change after each control period, and its end position in the
    start's frame. A skid-steer rover turns less than its base speeds say
    (how much less is the ground's and the tyres', not the controller's),
    so a turning run is measured against this path: what the terrain did
    to it."""
    header, xs, _, _ = terrain
    level = (header, xs, np.zeros_like(xs), np.zeros_like(xs))
    rover = Rover(rv, level, friction, args.dt, args.field_dx, args.ground, args.drive_loop,
                  args.integral_time_s)
    rover.settle(1.0)
    x0, y0 = (float(c) for c in rover.data.xpos[rover.chassis][:2])
    _, _, yaw0 = rover.attitude()
    base = rover.base(header["forward_mps"], header["yaw_rate"])
    yaws = []
    for _ in range(steps):
        rover.run(base, dt)
        yaws.append(wrap(rover.attitude()[2] - yaw0))
    x1, y1 = (float(c) for c in rover.data.xpos[rover.chassis][:2])
    c0, s0 = math.cos(yaw0), math.sin(yaw0)
    end = (c0 * (x1 - x0) + s0 * (y1 - y0), -s0 * (x1 - x0) + c0 * (y1 - y0))
    return yaws, end


def simulate(args):
    repo = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
    rv = load_rover(args.rover or os.path.join(repo, "config", "rover-oryx2.toml"))
    friction = args.friction if args.friction is not None else rv["contact"]["friction"]
    terrain = load_terrain(args.terrain, args.speed, args.duration)
    rover = Rover(rv, terrain, friction, args.dt, args.field_dx, args.ground, args.drive_loop,
                  args.integral_time_s)
    h = rover.header
    v, yaw_rate, hz = h["forward_mps"], h["yaw_rate"], h["control_hz"]
    dt = 1.0 / hz
    steps = int(round(h["duration_s"] * hz))
    rng = np.random.default_rng(args.seed)
    # Sensor realism, applied here: the IMU's errors (`Imu`), a quantised
    # rocker encoder, wheel-speed noise, and a delay of whole control
    # periods.
    quantum = 2 * math.pi / (1 << args.rocker_bits) if args.rocker_bits else 0.0
    delayed = []
    height_err = 0.0
    daemon = Daemon(repo, args.lcm_url) if args.controller == "daemon" else None
    rover.settle(1.0)
    imu = Imu(args, rng, rover.t, *rover.attitude())
    gyro = Gyro(args, rng) if args.gyro else None
    x_start = float(rover.data.xpos[rover.chassis][0])
    y_start = float(rover.data.xpos[rover.chassis][1])
    _, _, yaw0 = rover.attitude()
    # The heading error from the path the rover would drive on level
    # ground: straight ahead, or when turning the flat reference's.
    if yaw_rate != 0.0:
        ref_yaw, ref_end = flat_reference(rv, terrain, friction, args, steps, dt)
    else:
        ref_yaw, ref_end = [0.0] * steps, (v * steps * dt, 0.0)
    max_yaw = 0.0
    work = absw = 0.0
    rolled = [0.0] * 4
    moved = [0.0] * 4
    prev = rover.wheel_centres()
    ground_speed = None
    cmd = [0.0] * 4
    for k in range(steps):
        utime = 1_000_000 + k * int(round(dt * 1e6))
        roll, pitch, yaw = rover.attitude()
        q = rover.rocker()
        sample = (*imu.sample(rover.t, roll, pitch, yaw),
                  round(q / quantum) * quantum if quantum else q,
                  gyro.sample(rover.t, rover.body_rates()) if gyro else None)
        delayed.append(sample)
        roll_m, pitch_m, yaw_m, rocker_m, rates_m = delayed.pop(0) \
            if len(delayed) > args.delay_steps else delayed[0]
        # The wheel centres' heights above the chassis origin, now.
        zc = rover.data.xpos[rover.chassis][2]
        true_h = [c[2] - zc for c in rover.wheel_centres()]
        if args.controller == "off":
            cmd = rover.base(v, yaw_rate)
        elif args.controller == "oracle":
            cmd = rover.oracle(v, yaw_rate, dt)
        else:
            measured = rover.wheel_speeds() if ground_speed is None else ground_speed
            speeds = [s + args.wheel_speed_noise_mps * rng.standard_normal()
                      if args.wheel_speed_noise_mps > 0 else s for s in measured]
            cmd = daemon.step(utime, v, yaw_rate, roll_m, pitch_m, yaw_m, rocker_m, speeds,
                              rates_m)
            if daemon.heights is not None and k > 0:
                # Heights relative to their mean: the daemon's kinematic
                # model against the physics (references cancel).
                dm = np.array(daemon.heights) - np.mean(daemon.heights)
                tm = np.array(true_h) - np.mean(true_h)
                height_err = max(height_err, float(np.max(np.abs(dm - tm))))
        w, a = rover.run(cmd, dt, imu)
        work += w
        absw += a
        now = rover.wheel_centres()
        step = [now[i] - prev[i] for i in range(4)]
        length = [float(np.linalg.norm(d)) for d in step]
        _, _, yaw_now = rover.attitude()
        if args.wheel_speeds == "progress":
            # Each wheel centre's speed along its path over the period just
            # run, signed along the heading: what a wheel that never slips
            # would read (a ground-speed sensor), for the next sample.
            head = np.array([math.cos(yaw_now), math.sin(yaw_now), 0.0])
            ground_speed = [math.copysign(length[i] / dt, float(np.dot(step[i], head)))
                            for i in range(4)]
        for i in range(4):
            moved[i] += length[i]
            rolled[i] += abs(float(rover.data.qvel[rover.wheel_dof[i]])) * rover.radius * dt
        prev = now
        max_yaw = max(max_yaw, abs(wrap(yaw_now - yaw0 - ref_yaw[k])))
    _, _, yaw_end = rover.attitude()
    x_end = float(rover.data.xpos[rover.chassis][0])
    y_end = float(rover.data.xpos[rover.chassis][1])
    # Against the reference path from the start pose, in the start's frame.
    psi = ref_yaw[-1] if steps else 0.0
    xi, yi = ref_end
    c0, s0 = math.cos(yaw0), math.sin(yaw0)
    fx = c0 * (x_end - x_start) + s0 * (y_end - y_start)
    fy = -s0 * (x_end - x_start) + c0 * (y_end - y_start)
    lateral = -math.sin(psi) * (fx - xi) + math.cos(psi) * (fy - yi)
    return {
        "simulator": "mujoco",
        "scenario": h["scenario"],
        "controller": args.label or args.controller,
        "friction": friction,
        "seed": args.seed,
        # The sensor realism switches of this run (all zero: ideal sensors).
        "realism": {k: getattr(args, k) for k in REALISM},
        # What ROVER_WHEEL_STATE's speeds were: the joints' surface speeds,
        # or the wheel centres' progress (no slip in them).
        "wheel_speeds": args.wheel_speeds,
        "drive_loop": args.drive_loop,
        "integral_time_s": rover.integral_time_s if args.drive_loop == "pi" else None,
        "dt_s": args.dt,
        "ground": args.ground,
        "field_dx_m": args.field_dx if args.ground == "hfield" else None,
        "end_yaw_deg": math.degrees(wrap(yaw_end - yaw0 - psi)),
        "max_abs_yaw_deg": math.degrees(max_yaw),
        "lateral_offset_m": lateral,
        "distance_m": math.hypot(fx, fy),
        "steps": steps,
        # The path the figures are measured against: straight, or (turning)
        # the base speeds' path on level ground, which turned by this much.
        "reference_turn_deg": math.degrees(psi),
        # Slip: 1 - the distance each wheel centre moved over the distance
        # its surface rolled.
        "slip": {w: 1.0 - moved[i] / rolled[i] if rolled[i] > 0 else 0.0
                 for i, w in enumerate(WHEELS)},
        "tractive_energy_j": work,
        "absolute_wheel_work_j": absw,
        # The daemon's ROVER_FF_STATUS wheel heights against the physics,
        # the largest difference over the run, m (daemon runs only).
        "max_height_error_m": height_err if daemon else None,
    }


def self_test(rv):
    """The published conventions against the lcmtypes' comments, on
    blocks and ramps under the parked rover. Returns the failures."""
    xs = np.arange(-1.5, 2.0, 0.002)
    flat = np.zeros_like(xs)
    block = np.where((xs > 0.15) & (xs < 0.50), 0.04, 0.0)  # under a front wheel
    ramp = np.clip((xs - 0.0) * 0.2, 0.0, 0.2)  # the ground rises ahead
    header = {"scenario": "self-test", "forward_mps": 0.0, "yaw_rate": 0.0,
              "duration_s": 0.0, "control_hz": 20}
    cases = [
        # name, left, right, checks on (roll, pitch, rocker)
        ("block under FR", flat, block,
         [("rocker > 0 (raises the front-right wheel)", lambda r, p, q: q > 0.01),
          ("roll < 0 (right side up)", lambda r, p, q: r < -0.005),
          ("pitch < 0 (nose up)", lambda r, p, q: p < -0.002)]),
        ("block under FL", block, flat,
         [("rocker < 0 (the left rocker raises FL)", lambda r, p, q: q < -0.01),
          ("roll > 0 (left side up)", lambda r, p, q: r > 0.005)]),
        ("left side 4 cm up", flat + 0.04, flat,
         [("roll > 0 (left side up)", lambda r, p, q: r > 0.02),
          ("rocker ~ 0", lambda r, p, q: abs(q) < 0.005)]),
        ("ground rising ahead", ramp, ramp,
         [("pitch < 0 (nose up)", lambda r, p, q: p < -0.02),
          ("roll ~ 0", lambda r, p, q: abs(r) < 0.002)]),
    ]
    failures = []
    for name, left, right, checks in cases:
        rover = Rover(rv, (header, xs, left, right), 1.0, 0.00025)
        rover.settle(1.5)
        roll, pitch, _ = rover.attitude()
        q = rover.rocker()
        for what, ok in checks:
            good = ok(roll, pitch, q)
            print(f"self-test: {name}: {what}: roll {math.degrees(roll):+.2f}°, pitch "
                  f"{math.degrees(pitch):+.2f}°, rocker {math.degrees(q):+.2f}°: "
                  f"{'ok' if good else 'FAIL'}", file=sys.stderr)
            if not good:
                failures.append(f"{name}: {what}")
    # The drives' loop: climbing a 15° ramp at 0.1 m/s, each wheel's
    # surface speed against its command over the second second. The P
    # term alone gives way under the climb's torque; with the I term (an
    # integral time of 0.05 s, short enough to have settled by then) the
    # error is integrated out.
    slope = np.clip(xs * math.tan(math.radians(15.0)), 0.0, None)
    for loop, ok in (("p", lambda e: e > 0.02), ("pi", lambda e: e < 0.002)):
        rover = Rover(rv, (header, xs, slope, slope), 1.0, 0.00025, drive_loop=loop,
                      integral_time_s=0.05)
        rover.settle(0.5)
        errs = []
        for k in range(40):
            rover.run([0.1] * 4, 0.05)
            if k >= 20:
                errs.append(np.mean([abs(s - 0.1) for s in rover.wheel_speeds()]) / 0.1)
        e = float(np.mean(errs))
        good = ok(e)
        print(f"self-test: drive loop {loop} on a 15° climb at 0.1 m/s: mean speed error "
              f"{100 * e:.2f} %: {'ok' if good else 'FAIL'}", file=sys.stderr)
        if not good:
            failures.append(f"drive loop {loop}: speed error {100 * e:.2f} %")
    return failures


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--self-test", action="store_true",
                   help="check the published signs against the lcmtypes' conventions, and exit")
    p.add_argument("--terrain",
                   help="a profile from `truetrack sim --scenario NAME --export-terrain FILE`")
    p.add_argument("--controller", choices=["off", "oracle", "daemon"], default="off")
    p.add_argument("--label", help="the controller's name in the figures (e.g. the daemon's profile)")
    p.add_argument("--friction", type=float, help="wheel on ground (default: the rover file's)")
    p.add_argument("--dt", type=float, default=0.00025, help="physics step, s")
    p.add_argument("--ground", choices=["boxes", "hfield"], default="boxes",
                   help="the terrain as one box per segment of its profile (exact corners), "
                        "or as a height field")
    p.add_argument("--field-dx", type=float, default=0.01,
                   help="height-field cell along the track, m (--ground hfield)")
    p.add_argument("--rover", help="rover geometry (default config/rover-oryx2.toml)")
    p.add_argument("--lcm-url", help="LCM URL (daemon controller)")
    p.add_argument("--imu-noise-deg", type=float, default=0.0, help="RMS roll and pitch noise")
    p.add_argument("--imu-bias-deg", type=float, nargs=2, default=[0.0, 0.0],
                   metavar=("ROLL", "PITCH"), help="constant IMU bias")
    p.add_argument("--imu-lowpass-s", type=float, default=0.0,
                   help="time constant of the IMU's attitude filter (AHRS low-pass), s")
    p.add_argument("--imu-latency-s", type=float, default=0.0,
                   help="age of the attitude an IMU sample reports, s")
    p.add_argument("--imu-noise-corr-s", type=float, default=0.0,
                   help="correlation time of the IMU noise (0: white), s")
    p.add_argument("--imu-bias-walk-deg", type=float, default=0.0,
                   help="random walk of the IMU bias, degrees per sqrt(s)")
    p.add_argument("--wheel-speeds", choices=["joint", "progress"], default="joint",
                   help="ROVER_WHEEL_STATE's speeds: the wheel joints' surface speeds, or each "
                        "wheel centre's progress along its path (what a wheel that never slips "
                        "would read: a ground-speed sensor)")
    p.add_argument("--wheel-speed-noise-mps", type=float, default=0.0,
                   help="RMS noise on the published wheel speeds, m/s")
    p.add_argument("--gyro", action="store_true",
                   help="publish the chassis' body rates on ROVER_GYRO")
    p.add_argument("--gyro-noise-dps", type=float, default=0.0,
                   help="RMS noise on each body rate, °/s")
    p.add_argument("--gyro-bias-dps", type=float, nargs=3, default=[0.0, 0.0, 0.0],
                   help="the gyro's bias at the start, °/s (x y z)")
    p.add_argument("--gyro-bias-walk-dps", type=float, default=0.0,
                   help="random walk of the gyro's bias, °/s per √s")
    p.add_argument("--rocker-bits", type=int, default=0, help="rocker encoder bits per turn (0: exact)")
    p.add_argument("--delay-steps", type=int, default=0,
                   help="sensor samples reach the controller this many control periods late")
    p.add_argument("--speed", type=float, help="v_d, m/s (default: the terrain file's)")
    p.add_argument("--duration", type=float, help="run length, s (default: the terrain file's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drive-loop", choices=["p", "pi"], default="p",
                   help="the drives' speed regulator: the servos' P alone (default), or P and "
                        "I, as the EPOS2's")
    p.add_argument("--integral-time-s", type=float,
                   help="the speed regulator's integral time with --drive-loop pi, s "
                        "(default: the rover file's)")
    args = p.parse_args()
    if args.integral_time_s is not None and args.drive_loop != "pi":
        p.error("--integral-time-s is the I term's: it needs --drive-loop pi")
    if args.integral_time_s is not None and not args.integral_time_s > 0.0:
        p.error(f"--integral-time-s must be above 0 s, not {args.integral_time_s}")
    if args.self_test:
        repo = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
        rv = load_rover(args.rover or os.path.join(repo, "config", "rover-oryx2.toml"))
        failures = self_test(rv)
        print(json.dumps({"self_test": "fail" if failures else "ok", "failures": failures}))
        sys.exit(1 if failures else 0)
    if not args.terrain:
        p.error("--terrain is required")
    print(json.dumps(simulate(args)))


if __name__ == "__main__":
    main()
