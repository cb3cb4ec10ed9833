/* The bridge both ways, as nodes/mbed/gateway.py does it.

   Up (CAN to link): a frame is looked up in the DBC's list by identifier and length; one
   the DBC does not have, a remote or extended one, or one of another length is rejected and
   counted; a PSoC telemetry frame becomes its message, with the signals as cantools scales
   them (float64 where the scaling makes a float, integers where the DBC's scale is an
   integer) and `t_can_ns` the instant the frame was taken; other DBC frames (a command
   another tool put on the bus) are passed over.

   Down (link to CAN): a message must be a msgpack map of exactly the schema's fields for its
   type, version 1, numbers where numbers go (finite, not booleans), integers where integers
   go, and nothing after it; only the four commands are bridged, each to its frame, and a
   value outside the frame's signal range rejects the message (cantools' strict encoding).
   The signals are rounded to their raw value half to even, as Python's round does. */
#include "bridge.h"
#include "axebot.h"
#include "msgpack.h"
#include "udp.h"
#include <math.h>

struct bridge_counters bridge;

/* ------------------------------------------------------------------ up */

struct known_frame {
    uint32_t id;
    uint8_t length;
};

static const struct known_frame dbc_frames[] = {
    {AXEBOT_MBED_HEARTBEAT_FRAME_ID, AXEBOT_MBED_HEARTBEAT_LENGTH}, {AXEBOT_STOP_FRAME_ID, AXEBOT_STOP_LENGTH},
    {AXEBOT_TRAJECTORY_CIRCLE_FRAME_ID, AXEBOT_TRAJECTORY_CIRCLE_LENGTH},
    {AXEBOT_SET_GAINS_FRAME_ID, AXEBOT_SET_GAINS_LENGTH}, {AXEBOT_GOAL_POSE_FRAME_ID, AXEBOT_GOAL_POSE_LENGTH},
    {AXEBOT_ODOMETRY_POSE_FRAME_ID, AXEBOT_ODOMETRY_POSE_LENGTH},
    {AXEBOT_WHEEL_SPEEDS_FRAME_ID, AXEBOT_WHEEL_SPEEDS_LENGTH}, {AXEBOT_RANGES_FRAME_ID, AXEBOT_RANGES_LENGTH},
    {AXEBOT_COMPASS_ACCEL_FRAME_ID, AXEBOT_COMPASS_ACCEL_LENGTH},
    {AXEBOT_PSOC_STATUS_FRAME_ID, AXEBOT_PSOC_STATUS_LENGTH}, {AXEBOT_TASK_STATS_FRAME_ID, AXEBOT_TASK_STATS_LENGTH},
};

static int in_dbc(const struct can_frame *f)
{
    if (f->remote || f->extended)
        return 0;
    for (uint32_t i = 0; i < sizeof dbc_frames / sizeof dbc_frames[0]; i++)
        if (dbc_frames[i].id == f->id)
            return dbc_frames[i].length == f->dlc;
    return 0;
}

static struct mp_writer out;
static uint8_t *out_start;            /* 0 when no transmit buffer was free */

static void begin(const char *type, uint32_t fields)
{
    uint32_t capacity;
    out_start = udp_payload_buffer(&capacity);
    if (!out_start) {
        bridge.eth_unsent++;
        mp_writer_init(&out, 0, 0);                     /* writes go nowhere */
        return;
    }
    mp_writer_init(&out, out_start, capacity);
    mp_map(&out, fields + 2);
    mp_str(&out, "v");
    mp_int(&out, 1);
    mp_str(&out, "type");
    mp_str(&out, type);
}

static int finish(void)
{
    if (!out_start)
        return 0;
    if (out.overflow) {
        bridge.eth_unsent++;
        return 0;
    }
    udp_send((uint32_t)(out.p - out_start));
    return 1;
}

static void key_float(const char *key, double v)
{
    mp_str(&out, key);
    mp_float(&out, v);
}

static void key_int(const char *key, int64_t v)
{
    mp_str(&out, key);
    mp_int(&out, v);
}

static void odometry(const uint8_t *d, uint64_t t)
{
    struct axebot_odometry_pose_t s;
    axebot_odometry_pose_unpack(&s, d, AXEBOT_ODOMETRY_POSE_LENGTH);
    begin("odometry", 5);
    key_float("x_m", axebot_odometry_pose_x_decode(s.x));
    key_float("y_m", axebot_odometry_pose_y_decode(s.y));
    key_float("theta_rad", axebot_odometry_pose_theta_decode(s.theta));
    key_int("seq", s.seq);
    key_int("t_can_ns", (int64_t)t);
}

static void wheel_speeds(const uint8_t *d, uint64_t t)
{
    struct axebot_wheel_speeds_t s;
    axebot_wheel_speeds_unpack(&s, d, AXEBOT_WHEEL_SPEEDS_LENGTH);
    begin("wheel_speeds", 2);
    mp_str(&out, "wheel_radps");
    mp_array(&out, 3);
    mp_float(&out, axebot_wheel_speeds_wheel1_decode(s.wheel1));
    mp_float(&out, axebot_wheel_speeds_wheel2_decode(s.wheel2));
    mp_float(&out, axebot_wheel_speeds_wheel3_decode(s.wheel3));
    key_int("t_can_ns", (int64_t)t);
}

static void psoc_status(const uint8_t *d, uint64_t t)
{
    struct axebot_psoc_status_t s;
    axebot_psoc_status_unpack(&s, d, AXEBOT_PSOC_STATUS_LENGTH);
    begin("psoc_status", 2);
    mp_str(&out, "signals");                             /* every signal as a float */
    mp_map(&out, 6);
    key_float("mode", axebot_psoc_status_mode_decode(s.mode));
    key_float("watchdog_tripped", axebot_psoc_status_watchdog_tripped_decode(s.watchdog_tripped));
    key_float("heartbeat", axebot_psoc_status_heartbeat_decode(s.heartbeat));
    key_float("deadline_misses", axebot_psoc_status_deadline_misses_decode(s.deadline_misses));
    key_float("can_rx_errors", axebot_psoc_status_can_rx_errors_decode(s.can_rx_errors));
    key_float("can_rx_overruns", axebot_psoc_status_can_rx_overruns_decode(s.can_rx_overruns));
    key_int("t_can_ns", (int64_t)t);
}

static void ranges(const uint8_t *d, uint64_t t)
{
    struct axebot_ranges_t s;
    axebot_ranges_unpack(&s, d, AXEBOT_RANGES_LENGTH);
    const uint8_t raw[8] = {s.range1, s.range2, s.range3, s.range4, s.range5, s.range6, s.range7, s.range8};
    begin("ranges", 2);
    mp_str(&out, "raw");
    mp_array(&out, 8);
    for (int i = 0; i < 8; i++)
        mp_int(&out, raw[i]);
    key_int("t_can_ns", (int64_t)t);
}

static void compass_accel(const uint8_t *d, uint64_t t)
{
    struct axebot_compass_accel_t s;
    axebot_compass_accel_unpack(&s, d, AXEBOT_COMPASS_ACCEL_LENGTH);
    begin("compass_accel", 4);
    key_float("bearing_deg", axebot_compass_accel_bearing_decode(s.bearing));
    mp_str(&out, "accel_g");
    mp_array(&out, 2);
    mp_float(&out, axebot_compass_accel_accel_x_decode(s.accel_x));
    mp_float(&out, axebot_compass_accel_accel_y_decode(s.accel_y));
    key_int("compass_ok", s.compass_ok);
    key_int("t_can_ns", (int64_t)t);
}

static void task_stats(const uint8_t *d, uint64_t t)
{
    struct axebot_task_stats_t s;
    axebot_task_stats_unpack(&s, d, AXEBOT_TASK_STATS_LENGTH);
    begin("task_stats", 6);
    key_int("task", s.task);
    key_int("releases", s.releases);
    key_int("max_response_us", (int64_t)axebot_task_stats_max_response_decode(s.max_response));  /* scale 10 */
    key_int("deadline_misses", s.deadline_misses);
    key_int("lost_releases", s.lost_releases);
    key_int("t_can_ns", (int64_t)t);
}

struct uplink {
    uint32_t id;
    void (*send)(const uint8_t *data, uint64_t t_can_ns);
};

static const struct uplink uplinks[] = {
    {AXEBOT_ODOMETRY_POSE_FRAME_ID, odometry}, {AXEBOT_WHEEL_SPEEDS_FRAME_ID, wheel_speeds},
    {AXEBOT_PSOC_STATUS_FRAME_ID, psoc_status}, {AXEBOT_RANGES_FRAME_ID, ranges},
    {AXEBOT_COMPASS_ACCEL_FRAME_ID, compass_accel}, {AXEBOT_TASK_STATS_FRAME_ID, task_stats},
};

void bridge_from_can(const struct can_frame *frame, uint64_t t_can_ns)
{
    if (!in_dbc(frame)) {
        bridge.can_rejected++;
        return;
    }
    for (uint32_t i = 0; i < sizeof uplinks / sizeof uplinks[0]; i++) {
        if (uplinks[i].id == frame->id) {
            uplinks[i].send(frame->data, t_can_ns);
            if (finish())
                bridge.bridged++;
            return;
        }
    }
}

void bridge_heartbeat(uint8_t counter, int ethernet_ok)
{
    struct axebot_mbed_heartbeat_t hb = {.counter = counter, .ethernet_ok = (uint8_t)(ethernet_ok != 0)};
    struct can_frame f = {.id = AXEBOT_MBED_HEARTBEAT_FRAME_ID, .dlc = AXEBOT_MBED_HEARTBEAT_LENGTH};
    axebot_mbed_heartbeat_pack(f.data, &hb, sizeof f.data);
    can1_send(&f);
    begin("mbed_heartbeat", 4);
    key_int("counter", counter);
    key_int("can_frames_bridged", bridge.bridged);
    key_int("can_frames_rejected", bridge.can_rejected);
    key_int("eth_rejected", bridge.eth_rejected);
    finish();
}

/* ------------------------------------------------------------------ down */

#define MAX_ENTRIES 12
#define MAX_FIELDS 5

struct entry {
    struct mp_value key, value;
};

struct command {
    const char *type;
    const char *fields[MAX_FIELDS];       /* the last, seq, an integer; the others numbers */
    uint32_t count;
    int (*to_frame)(const double *v, struct can_frame *f);
};

static int goal(const double *v, struct can_frame *f)
{
    if (!axebot_goal_pose_x_is_in_phys_range(v[0]) || !axebot_goal_pose_y_is_in_phys_range(v[1])
        || !axebot_goal_pose_theta_is_in_phys_range(v[2]))
        return 0;
    struct axebot_goal_pose_t s = {.x = axebot_goal_pose_x_encode(v[0]), .y = axebot_goal_pose_y_encode(v[1]),
                                   .theta = axebot_goal_pose_theta_encode(v[2])};
    f->id = AXEBOT_GOAL_POSE_FRAME_ID;
    return axebot_goal_pose_pack(f->data, &s, sizeof f->data);
}

static int stop(const double *v, struct can_frame *f)
{
    (void)v;
    struct axebot_stop_t s = {.reason = axebot_stop_reason_encode(1)};
    f->id = AXEBOT_STOP_FRAME_ID;
    return axebot_stop_pack(f->data, &s, sizeof f->data);
}

static int trajectory(const double *v, struct can_frame *f)
{
    if (!axebot_trajectory_circle_radius_is_in_phys_range(v[0])
        || !axebot_trajectory_circle_omega_is_in_phys_range(v[1])
        || !axebot_trajectory_circle_theta_is_in_phys_range(v[2]))
        return 0;
    struct axebot_trajectory_circle_t s = {.radius = axebot_trajectory_circle_radius_encode(v[0]),
                                           .omega = axebot_trajectory_circle_omega_encode(v[1]),
                                           .theta = axebot_trajectory_circle_theta_encode(v[2])};
    f->id = AXEBOT_TRAJECTORY_CIRCLE_FRAME_ID;
    return axebot_trajectory_circle_pack(f->data, &s, sizeof f->data);
}

static int gains(const double *v, struct can_frame *f)
{
    if (!axebot_set_gains_kp_is_in_phys_range(v[0]) || !axebot_set_gains_ki_is_in_phys_range(v[1])
        || !axebot_set_gains_wheel_kp_is_in_phys_range(v[2]) || !axebot_set_gains_wheel_ki_is_in_phys_range(v[3]))
        return 0;
    struct axebot_set_gains_t s = {.kp = axebot_set_gains_kp_encode(v[0]), .ki = axebot_set_gains_ki_encode(v[1]),
                                   .wheel_kp = axebot_set_gains_wheel_kp_encode(v[2]),
                                   .wheel_ki = axebot_set_gains_wheel_ki_encode(v[3])};
    f->id = AXEBOT_SET_GAINS_FRAME_ID;
    return axebot_set_gains_pack(f->data, &s, sizeof f->data);
}

static const struct command commands[] = {
    {"goal", {"x_m", "y_m", "theta_rad", "seq"}, 4, goal},
    {"stop", {"seq"}, 1, stop},
    {"trajectory", {"radius_m", "omega_radps", "theta_rad", "seq"}, 4, trajectory},
    {"gains", {"kp", "ki", "wheel_kp", "wheel_ki", "seq"}, 5, gains},
};

static const struct mp_value *lookup(const struct entry *e, uint32_t n, const char *key)
{
    for (uint32_t i = 0; i < n; i++)
        if (mp_str_is(&e[i].key, key))
            return &e[i].value;
    return 0;
}

static int version_one(const struct mp_value *v)
{
    /* the schema compares with ==, so 1.0 and true are version 1 too */
    return v && ((v->kind == MP_INT || v->kind == MP_BOOL) ? v->i == 1 : v->kind == MP_FLOAT && v->f == 1.0);
}

/* a number field's value as a double, or 0 when it is not one */
static int number(const struct mp_value *v, int integer_only, double *out_value)
{
    if (!v)
        return 0;
    if (v->kind == MP_INT)
        *out_value = (double)v->i;
    else if (v->kind == MP_UINT)
        *out_value = (double)v->u;
    else if (v->kind == MP_FLOAT && !integer_only && isfinite(v->f))
        *out_value = v->f;
    else
        return 0;
    return 1;
}

/* the message's entries, a later key replacing an earlier one as in a Python dict; 0 when it is not a map */
static uint32_t read_entries(const uint8_t *message, uint32_t length, struct entry *e)
{
    struct mp_reader r;
    mp_reader_init(&r, message, length);
    uint32_t n = mp_read_map(&r), kept = 0;
    if (r.error || n > MAX_ENTRIES)
        return 0;
    for (uint32_t i = 0; i < n; i++) {
        struct entry next;
        mp_read_value(&r, &next.key);
        mp_read_value(&r, &next.value);
        if (r.error || next.key.kind != MP_STR)
            return 0;
        uint32_t j = 0;
        while (j < kept && !mp_same_str(&e[j].key, &next.key))
            j++;
        e[j] = next;
        if (j == kept)
            kept++;
    }
    return r.p == r.end ? kept : 0;                     /* nothing may follow the map */
}

static const struct command *command_of(const struct entry *e, uint32_t n)
{
    const struct mp_value *type = lookup(e, n, "type");
    if (!version_one(lookup(e, n, "v")) || !type)
        return 0;
    for (uint32_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
        if (mp_str_is(type, commands[i].type))
            return n == commands[i].count + 2 ? &commands[i] : 0;
    return 0;
}

void bridge_from_link(const uint8_t *message, uint32_t length)
{
    struct entry e[MAX_ENTRIES];
    uint32_t n = read_entries(message, length, e);
    const struct command *c = n ? command_of(e, n) : 0;
    double v[MAX_FIELDS];
    struct can_frame f = {0};
    int ok = c != 0;
    for (uint32_t i = 0; ok && i < c->count; i++)
        ok = number(lookup(e, n, c->fields[i]), i == c->count - 1, &v[i]);
    int dlc = ok ? c->to_frame(v, &f) : 0;
    if (dlc <= 0) {
        bridge.eth_rejected++;
        return;
    }
    f.dlc = (uint8_t)dlc;
    if (can1_send(&f))
        bridge.bridged++;
}

void bridge_reject_link(void)
{
    bridge.eth_rejected++;
}
