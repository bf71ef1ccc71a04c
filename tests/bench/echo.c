/* The latency floor: republish every ROVER_IMU message at once on
 * ECHO_ROVER_IMU, with Debian's liblcm. usage: echo URL */
#include <lcm/lcm.h>
#include <stdio.h>

static void on_msg(const lcm_recv_buf_t *rbuf, const char *channel, void *user) {
  (void)channel;
  lcm_publish((lcm_t *)user, "ECHO_ROVER_IMU", rbuf->data, rbuf->data_size);
}

int main(int argc, char **argv) {
  lcm_t *lcm = lcm_create(argc > 1 ? argv[1] : NULL);
  if (!lcm) {
    fprintf(stderr, "echo: lcm_create failed\n");
    return 1;
  }
  lcm_subscription_t *sub = lcm_subscribe(lcm, "ROVER_IMU", on_msg, lcm);
  lcm_subscription_set_queue_capacity(sub, 10000);
  for (;;) lcm_handle(lcm);
}
