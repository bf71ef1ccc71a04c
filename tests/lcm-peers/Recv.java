// Java LCM peer: subscribes to ROVER_.*, decodes each message with the
// classes of truetrack-types.jar (lcm-gen -j), and prints the channel, the
// decoded utime and the message re-encoded as hex, for the first message
// on each of N distinct channels.
//   java -cp lcm.jar:truetrack-types.jar:. Recv URL N
import java.io.ByteArrayOutputStream;
import java.io.DataOutputStream;
import java.io.IOException;
import java.util.TreeMap;
import java.util.concurrent.LinkedBlockingQueue;
import java.util.concurrent.TimeUnit;
import lcm.lcm.LCM;
import lcm.lcm.LCMDataInputStream;
import lcm.lcm.LCMEncodable;
import lcm.lcm.LCMSubscriber;

public class Recv {
  public static void main(String[] args) throws Exception {
    LCM lcm = new LCM(args[0]);
    int want = Integer.parseInt(args[1]);
    LinkedBlockingQueue<String> out = new LinkedBlockingQueue<>();
    lcm.subscribe("ROVER_.*", new LCMSubscriber() {
      public void messageReceived(LCM l, String channel, LCMDataInputStream ins) {
        try {
          LCMEncodable m;
          long utime;
          switch (channel) {
            case "ROVER_IMU": { truetrack.imu_t x = new truetrack.imu_t(ins); m = x; utime = x.utime; break; }
            case "ROVER_ROCKER": { truetrack.rocker_t x = new truetrack.rocker_t(ins); m = x; utime = x.utime; break; }
            case "ROVER_DRIVE": { truetrack.drive_cmd_t x = new truetrack.drive_cmd_t(ins); m = x; utime = x.utime; break; }
            case "ROVER_WHEEL_CMD": { truetrack.wheel_cmd_t x = new truetrack.wheel_cmd_t(ins); m = x; utime = x.utime; break; }
            default: return;
          }
          ByteArrayOutputStream bytes = new ByteArrayOutputStream();
          m.encode(new DataOutputStream(bytes));
          StringBuilder hex = new StringBuilder();
          for (byte b : bytes.toByteArray()) hex.append(String.format("%02x", b));
          out.add(channel + " " + utime + " " + hex);
        } catch (IOException e) {
          out.add(channel + " DECODE-ERROR " + e.getMessage());
        }
      }
    });
    // The first message on each of `want` distinct channels, sorted.
    TreeMap<String, String> first = new TreeMap<>();
    long deadline = System.currentTimeMillis() + 15000;
    while (first.size() < want && System.currentTimeMillis() < deadline) {
      String line = out.poll(100, TimeUnit.MILLISECONDS);
      if (line != null) first.putIfAbsent(line.split(" ")[0], line);
    }
    for (String line : first.values()) System.out.println(line);
    System.exit(first.size() >= want ? 0 : 1);
  }
}
