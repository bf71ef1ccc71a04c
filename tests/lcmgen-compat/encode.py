"""Encode the same values as encode.c with lcm-gen's Python output."""
import sys

sys.path.insert(0, sys.argv[1])
import truetrack  # noqa: E402
import tttest  # noqa: E402


def emit(name, m):
    fp = int.from_bytes(type(m)._get_packed_fingerprint(), "big")
    print(name, "%016x" % fp, m.encode().hex())


imu = truetrack.imu_t()
imu.utime, imu.roll, imu.pitch, imu.yaw = 1700000000123456, 0.1, -0.25, 3.0
emit("truetrack.imu_t", imu)
rk = truetrack.rocker_t()
rk.utime, rk.angle = -5, 0.0625
emit("truetrack.rocker_t", rk)
dc = truetrack.drive_cmd_t()
dc.utime, dc.forward_velocity, dc.yaw_rate = 42, 0.13, -0.05
emit("truetrack.drive_cmd_t", dc)
wc = truetrack.wheel_cmd_t()
wc.utime, wc.source_utime, wc.velocity = 7, 6, [0.13, 0.1838, -0.5, 1e-9]
emit("truetrack.wheel_cmd_t", wc)
ws = truetrack.wheel_state_t()
ws.utime = 9
ws.velocity = [1.0, 2.0, 3.0, 4.0]
ws.current = [0.5, -0.5, 1.25, 0.0]
ws.position = [-100000, 0, 7, 2147483647]
ws.statusword = [0x0637, 0x0027, -1, 8]
emit("truetrack.wheel_state_t", ws)
ds = truetrack.drive_status_t()
ds.utime = 11
ds.node_id = [1, 2, 3, 4]
ds.state = [5, 5, 8, 2]
ds.emcy_code = [0, 0, 0x3210, -32768]
ds.error_register = [0, 1, 2, -128]
ds.heartbeat_age = [0.01, 0.02, -1.0, 1.5]
ds.bus_state = 1
ds.tx_frames, ds.rx_frames, ds.error_frames = 123456789, 987654321, 3
ds.fault = "FR: overcurrent (0x2310)"
emit("truetrack.drive_status_t", ds)
ff = truetrack.ff_status_t()
ff.utime = 13
ff.kinematic_height = [-0.05, -0.04, -0.05, -0.06]
ff.pseudo_height = [0.0, 0.01, 0.0, -0.01]
ff.vertical_velocity = [0.0, 0.13, 0.0, 0.0]
ff.wheel_velocity = [0.13, 0.1838, 0.13, 0.13]
ff.reference_wheel, ff.estimator, ff.flags = 2, 3, 0x88
ff.compute_time_us, ff.rejected_inputs = 0.25, 17
ff.angle_noise_deg, ff.rate_noise_dps, ff.window_s = 0.3, 0.05, 0.35
ff.odometry_m = [12.5, -0.25]
emit("truetrack.ff_status_t", ff)
gy = truetrack.gyro_t()
gy.utime, gy.rate_x, gy.rate_y, gy.rate_z = 19, 0.01, -0.125, 2.5
emit("truetrack.gyro_t", gy)
fr = truetrack.fault_reset_t()
fr.utime, fr.wheel_mask = 15, 15
emit("truetrack.fault_reset_t", fr)
ae = truetrack.arm_estimate_t()
ae.utime, ae.side, ae.relief_m = 21, 1, 0.08
ae.crossing_arm_m, ae.crossing_arm_se_m, ae.crossings = 0.3197, 0.0003, 2
ae.arm_m, ae.arm_se_m, ae.configured_arm_m, ae.suggested = 0.3201, 0.0002, 0.33, True
emit("truetrack.arm_estimate_t", ae)

def inner(a, name, v):
    i = tttest.inner_t()
    i.a, i.name, i.v = a, name, v
    return i

o = tttest.outer_t()
o.utime, o.n = 99, 2
o.items = [inner(-2, "first", [1.5, -2.5]), inner(300, "", [0.0, 1e300])]
o.m = 2
o.grid = [[1, -1], [2, -2], [3, -3]]
o.flags = [True, False]
o.raw = b"\xde\xad"
o.tags = ["alpha", "beta"]
o.f = -0.75
o.single = inner(5, "one", [0.25, 0.5])
o.big = [i * 1000 - 20000 for i in range(40)]
emit("tttest.outer_t", o)
