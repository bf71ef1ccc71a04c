"""Python LCM peer for the cross-language tests (PyPI `lcm` wheel for the
transport, types from Debian's `lcm-gen -p`).

  peer.py TYPES_DIR URL send        publish the four contract messages
  peer.py TYPES_DIR URL recv N      print "channel hex" for the first message
                                    on each of N distinct channels
"""
import sys
import time

sys.path.insert(0, sys.argv[1])
import lcm  # noqa: E402
from truetrack import drive_cmd_t, imu_t, rocker_t, wheel_cmd_t  # noqa: E402

url, mode = sys.argv[2], sys.argv[3]
lc = lcm.LCM(url)

if mode == "send":
    imu = imu_t()
    imu.utime, imu.roll, imu.pitch, imu.yaw = 111, 0.1, -0.2, 0.3
    rk = rocker_t()
    rk.utime, rk.angle = 222, 0.05
    dc = drive_cmd_t()
    dc.utime, dc.forward_velocity, dc.yaw_rate = 333, 0.13, -0.01
    wc = wheel_cmd_t()
    wc.utime, wc.source_utime, wc.velocity = 444, 440, [0.13, 0.18, -0.13, 0.0]
    # Repeat, so a subscriber that joins a little late still hears them.
    for _ in range(20):
        for ch, m in (("ROVER_IMU", imu), ("ROVER_ROCKER", rk), ("ROVER_DRIVE", dc), ("ROVER_WHEEL_CMD", wc)):
            lc.publish(ch, m.encode())
        time.sleep(0.1)
else:
    want = int(sys.argv[4])
    got = {}

    def handler(channel, data):
        got.setdefault(channel, data)

    lc.subscribe("ROVER_.*", handler)
    deadline = time.time() + 15
    while len(got) < want and time.time() < deadline:
        lc.handle_timeout(100)
    for channel in sorted(got):
        print(channel, got[channel].hex(), flush=True)
    sys.exit(0 if len(got) >= want else 1)
