"""The paper's controller as a lab would write it: a plain Python LCM node
(PyPI `lcm` wheel), eqs. 1-4 (eq. 4 fixed), Algorithm 1 on mean-centred
heights, eq. 5 over one step. For the latency comparison only.
usage: paper_node.py TYPES_DIR URL"""
import math
import sys

sys.path.insert(0, sys.argv[1])
import lcm  # noqa: E402
from truetrack import drive_cmd_t, imu_t, rocker_t, wheel_cmd_t  # noqa: E402

RHO, ELL, PHI = 0.861, 0.330, math.radians(8.5)
lc = lcm.LCM(sys.argv[2])
state = {"rocker": 0.0, "vd": 0.0, "prev": None}


def heights(roll, pitch, th):
    s, c = 0.5 * RHO * math.sin(roll), ELL * math.cos(roll)
    return [s - c * math.sin(th + pitch + PHI), -s + c * math.sin(th - pitch - PHI),
            s + c * math.sin(th + pitch - PHI), -s - c * math.sin(th - pitch + PHI)]


def pseudo(h):
    mean = sum(h) / 4
    dom = max(range(4), key=lambda i: abs(h[i] - mean))
    ref = min(h) if h[dom] - mean > 0 else max(h)
    return [x - ref for x in h]


def on_rocker(ch, data):
    state["rocker"] = rocker_t.decode(data).angle


def on_drive(ch, data):
    state["vd"] = drive_cmd_t.decode(data).forward_velocity


def on_imu(ch, data):
    m = imu_t.decode(data)
    p = pseudo(heights(m.roll, m.pitch, state["rocker"]))
    vd = state["vd"]
    out = wheel_cmd_t()
    out.utime = out.source_utime = m.utime
    if state["prev"] is None:
        out.velocity = [vd] * 4
    else:
        t0, p0 = state["prev"]
        dt = (m.utime - t0) * 1e-6
        out.velocity = [math.copysign(math.sqrt(((a - b) / dt) ** 2 + vd * vd), vd) if vd else 0.0
                        for a, b in zip(p, p0)]
    state["prev"] = (m.utime, p)
    lc.publish("ROVER_WHEEL_CMD", out.encode())


lc.subscribe("ROVER_ROCKER", on_rocker)
lc.subscribe("ROVER_DRIVE", on_drive)
lc.subscribe("ROVER_IMU", on_imu)
while True:
    lc.handle()
