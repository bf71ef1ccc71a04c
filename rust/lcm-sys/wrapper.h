#include <lcm/lcm.h>
#include <lcm/eventlog.h>
