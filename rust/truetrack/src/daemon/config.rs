//! The daemon's configuration: a TOML file naming a controller profile,
//! with overrides, the channels, the trigger, the safety thresholds and the
//! real-time settings. A bad file fails at start with the file, the key and
//! the reason.

use std::path::Path;

use serde::{Deserialize, Serialize};
use truetrack_core::{ControllerConfig, Profile};

/// Channel names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Channels {
    /// `imu_t` in.
    pub imu: String,
    /// `rocker_t` in.
    pub rocker: String,
    /// `drive_cmd_t` in.
    pub drive: String,
    /// `wheel_state_t` in (measured wheel speeds).
    pub wheel_state: String,
    /// `gyro_t` in (the IMU's body rates; optional).
    pub gyro: String,
    /// `wheel_cmd_t` out.
    pub wheel_cmd: String,
    /// `ff_status_t` out.
    pub ff_status: String,
    /// `arm_estimate_t` out (the arm's watch, `watch.arm`).
    pub arm: String,
}

impl Default for Channels {
    fn default() -> Self {
        use truetrack_msgs::channels as c;
        Self {
            imu: c::IMU.into(),
            rocker: c::ROCKER.into(),
            drive: c::DRIVE.into(),
            wheel_state: c::WHEEL_STATE.into(),
            gyro: c::GYRO.into(),
            wheel_cmd: c::WHEEL_CMD.into(),
            ff_status: c::FF_STATUS.into(),
            arm: c::ARM.into(),
        }
    }
}

/// What makes the controller step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerMode {
    /// One step per IMU sample, dt from the samples' `utime`.
    #[default]
    Sensor,
    /// A fixed rate with absolute deadlines, on the latest samples.
    Timer,
}

/// The trigger.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Trigger {
    /// `sensor` or `timer`.
    pub mode: TriggerMode,
    /// Timer rate, Hz (up to 1000).
    pub rate_hz: f64,
    /// A step uses the newest rocker sample whose `utime` is within this of
    /// the IMU sample's, s.
    pub max_skew_s: f64,
    /// Sensor trigger: at most this many steps a second. IMU samples that
    /// arrive faster are merged (the newest is used) and counted, so a
    /// flooding sensor cannot flood the drives' bus, Hz.
    pub max_rate_hz: f64,
}

impl Default for Trigger {
    fn default() -> Self {
        Self {
            mode: TriggerMode::Sensor,
            rate_hz: 50.0,
            max_skew_s: 0.05,
            max_rate_hz: 250.0,
        }
    }
}

/// Timeouts and thresholds, judged by arrival time (monotonic clock) and
/// by the skew between samples, never by a sample's `utime` against the
/// host's clock.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// No drive command for this long: ramp to zero, s (0 disables).
    pub drive_timeout_s: f64,
    /// A sensor older than this: base speeds, no compensation, s.
    pub stale_s: f64,
    /// A sensor older than this: stop, s.
    pub stop_s: f64,
    /// Consecutive increasing samples behind the current timeline that make
    /// it a new one (a sensor restarted).
    pub resync_after: u32,
    /// Use measured wheel speeds from `wheel_state_t` when fresher than
    /// this, s (0: never).
    pub wheel_state_max_age_s: f64,
    /// No wheel speed is ever published above this, whatever the profile,
    /// m/s.
    pub max_speed_mps: f64,
    /// No wheel speed changes faster than this on the arrival clock,
    /// whatever the profile and whatever the samples' `utime` say, m/s².
    pub max_accel_mps2: f64,
    /// With no IMU sample for `stale_s`, the daemon steps on its own clock
    /// at this rate (stale, then stop tiers), so the drives and a listener
    /// keep hearing why the rover stopped, Hz.
    pub watchdog_hz: f64,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            drive_timeout_s: 0.5,
            stale_s: 0.2,
            stop_s: 1.0,
            resync_after: 3,
            wheel_state_max_age_s: 0.2,
            max_speed_mps: 0.5,
            max_accel_mps2: 2.0,
            watchdog_hz: 20.0,
        }
    }
}

/// Real-time settings, applied once at start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rt {
    /// SCHED_FIFO priority of the RT thread (1-99; 0 = normal scheduling).
    pub priority: i32,
    /// CPU to pin the RT thread to (none when absent).
    pub cpu: Option<usize>,
    /// CPU to pin the I/O thread to (none when absent): with `cpu`, the
    /// two threads never take each other's core.
    pub io_cpu: Option<usize>,
    /// Lock all memory (mlockall).
    pub mlockall: bool,
    /// Capacity of each crossbeam queue between the threads, messages.
    pub queue_capacity: usize,
    /// After handing an IMU sample to the RT thread, the I/O thread
    /// busy-waits up to this long for the step before sleeping, µs (saves a
    /// thread wake-up per step; 0 disables). It ends when the step comes,
    /// a few µs after the sample when the RT thread was awake for it.
    pub io_spin_us: u32,
    /// The RT thread wakes shortly before the next IMU sample is due (from
    /// the samples' own grid) and busy-waits for it: the hand-over then
    /// costs no wake-up. The window holds the arrivals' jitter, at most
    /// this many µs either side (and an eighth of the period); 0 disables.
    pub anticipate_us: u32,
    /// The RT thread busy-waits this long for an input before sleeping, µs
    /// (saves its wake-up per step; for an RT thread on a core of its own:
    /// `rt.cpu` on an isolated CPU; 0 disables).
    pub rt_spin_us: u32,
    /// A step's status goes out this long after its command, µs (0: right
    /// behind it). Each datagram wakes every receiver on the group, and a
    /// status right behind the command competes for the cores with the
    /// command's consumer waking for it. It still comes before the next
    /// step's command.
    pub status_delay_us: u32,
    /// With `cpu` and `io_cpu` unset: while the RT thread anticipates the
    /// IMU samples, it runs on the last CPU the process may use and the
    /// I/O thread on the one before (an anticipating thread busy-waits,
    /// and would otherwise hold the core the woken I/O thread needs); both
    /// go back to every CPU without anticipation.
    pub pin_while_anticipating: bool,
    /// After a step whose IMU sample it was awake for, the RT thread stays
    /// awake this long, µs, and at most a quarter of the samples' period,
    /// busy-waiting for an input before it sleeps (0: sleeps at once). Its
    /// core is then still running when the step's command goes out and its
    /// consumers wake, where a core that has just gone idle wakes late.
    pub linger_us: u32,
}

impl Default for Rt {
    fn default() -> Self {
        Self {
            priority: 0,
            cpu: None,
            io_cpu: None,
            mlockall: false,
            queue_capacity: 1024,
            io_spin_us: 300,
            anticipate_us: 1000,
            rt_spin_us: 0,
            status_delay_us: 300,
            pin_while_anticipating: true,
            linger_us: 1000,
        }
    }
}

/// What the daemon measures of the rover while it drives, off the
/// real-time path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Watch {
    /// Measure the arm on every straight crossing of an obstacle under one
    /// side, as `truetrack calibrate` does from a log, and say what each
    /// crossing and all of them give (the daemon's log; replay's too).
    pub arm: bool,
}

impl Default for Watch {
    fn default() -> Self {
        Self { arm: true }
    }
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    profile: Profile,
    #[serde(default)]
    lcm_url: Option<String>,
    #[serde(default)]
    channels: Channels,
    #[serde(default)]
    trigger: Trigger,
    #[serde(default)]
    safety: Safety,
    #[serde(default)]
    rt: Rt,
    #[serde(default)]
    watch: Watch,
    #[serde(default)]
    controller: toml::Table,
}

/// liblcm's URL when neither the config nor `LCM_DEFAULT_URL` names one.
pub const LIBLCM_DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0";

/// The daemon's whole configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonConfig {
    /// The profile the controller settings start from.
    pub profile: Profile,
    /// LCM URL (liblcm's default when absent).
    pub lcm_url: Option<String>,
    /// Channels.
    pub channels: Channels,
    /// Trigger.
    pub trigger: Trigger,
    /// Safety.
    pub safety: Safety,
    /// Real-time settings.
    pub rt: Rt,
    /// What is measured while driving.
    pub watch: Watch,
    /// The controller: the profile with the file's `[controller]` overrides.
    pub controller: ControllerConfig,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self::for_profile(Profile::Truetrack)
    }
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{origin}: {reason}")]
pub struct ConfigFileError {
    /// The file (or "defaults").
    pub origin: String,
    /// The key and what is wrong.
    pub reason: String,
}

fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl DaemonConfig {
    /// Defaults for a profile.
    pub fn for_profile(profile: Profile) -> Self {
        Self {
            profile,
            lcm_url: None,
            channels: Channels::default(),
            trigger: Trigger::default(),
            safety: Safety::default(),
            rt: Rt::default(),
            watch: Watch::default(),
            controller: profile.config(),
        }
    }

    /// Load a file.
    pub fn load(path: &Path) -> Result<Self, ConfigFileError> {
        Self::load_with_profile(path, None)
    }

    /// Load a file, with `profile` (when given) in place of the file's; the
    /// file's `[controller]` overrides apply to it.
    pub fn load_with_profile(
        path: &Path,
        profile: Option<Profile>,
    ) -> Result<Self, ConfigFileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigFileError {
            origin: origin.clone(),
            reason: e.to_string(),
        })?;
        Self::parse_with_profile(&text, &origin, profile)
    }

    /// Parse TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigFileError> {
        Self::parse_with_profile(text, origin, None)
    }

    /// Parse TOML text with `profile` (when given) in place of the file's.
    pub fn parse_with_profile(
        text: &str,
        origin: &str,
        profile: Option<Profile>,
    ) -> Result<Self, ConfigFileError> {
        let err = |reason: String| ConfigFileError {
            origin: origin.to_string(),
            reason,
        };
        let mut f: File =
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        if let Some(p) = profile {
            f.profile = p;
        }
        let mut base = toml::Table::try_from(f.profile.config()).map_err(|e| err(e.to_string()))?;
        merge(&mut base, &f.controller);
        let controller: ControllerConfig = toml::Value::Table(base)
            .try_into()
            .map_err(|e: toml::de::Error| err(format!("in [controller]: {}", e.message())))?;
        let cfg = Self {
            profile: f.profile,
            lcm_url: f.lcm_url,
            channels: f.channels,
            trigger: f.trigger,
            safety: f.safety,
            rt: f.rt,
            watch: f.watch,
            controller,
        };
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    /// The LCM URL the daemon uses, and where it comes from: the config (or
    /// `--lcm-url`), `LCM_DEFAULT_URL`, or liblcm's default.
    pub fn url_in_use(&self) -> (String, &'static str) {
        match &self.lcm_url {
            Some(u) => (u.clone(), "the config or --lcm-url"),
            None => match std::env::var("LCM_DEFAULT_URL") {
                Ok(u) => (u, "LCM_DEFAULT_URL"),
                Err(_) => (LIBLCM_DEFAULT_URL.to_string(), "liblcm's default"),
            },
        }
    }

    /// The configuration as TOML, every key with its value (keys without
    /// a value, `lcm_url` and `rt.cpu` when unset, are left out).
    pub fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::new();
        t.insert("profile".into(), self.profile.name().into());
        if let Some(u) = &self.lcm_url {
            t.insert("lcm_url".into(), u.clone().into());
        }
        let mut put = |k: &str, v: Result<toml::Value, toml::ser::Error>| {
            t.insert(k.into(), v.expect("the config's types serialise to TOML"));
        };
        put("channels", toml::Value::try_from(&self.channels));
        put("trigger", toml::Value::try_from(self.trigger));
        put("safety", toml::Value::try_from(self.safety));
        put("rt", toml::Value::try_from(self.rt));
        put("watch", toml::Value::try_from(self.watch));
        put("controller", toml::Value::try_from(self.controller));
        t
    }

    /// Every key, dotted (`controller.derivative.window_s`), with its value
    /// in TOML; the optional keys that are unset have `None`. TOML has no
    /// null, so the keys come from the config as JSON (where an unset
    /// option is `null`) and the values from its TOML.
    pub fn keys(&self) -> Vec<(String, Option<String>)> {
        fn walk(
            prefix: &str,
            j: &serde_json::Map<String, serde_json::Value>,
            t: Option<&toml::Table>,
            out: &mut Vec<(String, Option<String>)>,
        ) {
            for (k, v) in j {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                let tv = t.and_then(|t| t.get(k));
                match v {
                    serde_json::Value::Object(sub) => {
                        walk(&key, sub, tv.and_then(toml::Value::as_table), out)
                    }
                    serde_json::Value::Null => out.push((key, None)),
                    _ => out.push((key, tv.map(toml::Value::to_string))),
                }
            }
        }
        let json = serde_json::json!({
            "profile": self.profile.name(),
            "lcm_url": self.lcm_url,
            "channels": self.channels,
            "trigger": self.trigger,
            "safety": self.safety,
            "rt": self.rt,
            "watch": self.watch,
            "controller": self.controller,
        });
        let mut out = Vec::new();
        let table = self.to_table();
        walk(
            "",
            json.as_object().expect("an object"),
            Some(&table),
            &mut out,
        );
        out.sort();
        out
    }

    /// Check every value; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.controller
            .validate()
            .map_err(|e| format!("invalid `controller.{}`: {}", e.key, e.reason))?;
        let t = &self.trigger;
        if !(t.rate_hz > 0.0 && t.rate_hz <= 1000.0) {
            return Err(format!(
                "invalid `trigger.rate_hz`: {} must be in (0, 1000] Hz",
                t.rate_hz
            ));
        }
        if !(t.max_skew_s > 0.0 && t.max_skew_s <= 1.0) {
            return Err(format!(
                "invalid `trigger.max_skew_s`: {} must be in (0, 1] s",
                t.max_skew_s
            ));
        }
        let s = &self.safety;
        for (k, v) in [
            ("safety.drive_timeout_s", s.drive_timeout_s),
            ("safety.wheel_state_max_age_s", s.wheel_state_max_age_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("invalid `{k}`: {v} must be 0 or more seconds"));
            }
        }
        if !(s.stale_s > 0.0 && s.stop_s > s.stale_s && s.stop_s.is_finite()) {
            return Err(format!(
                "invalid `safety.stop_s`: need 0 < stale_s ({}) < stop_s ({})",
                s.stale_s, s.stop_s
            ));
        }
        if !(t.max_rate_hz > 0.0 && t.max_rate_hz <= 10_000.0) {
            return Err(format!(
                "invalid `trigger.max_rate_hz`: {} must be in (0, 10000] Hz",
                t.max_rate_hz
            ));
        }
        if !(s.max_speed_mps > 0.0 && s.max_speed_mps <= 10.0) {
            return Err(format!(
                "invalid `safety.max_speed_mps`: {} must be in (0, 10] m/s",
                s.max_speed_mps
            ));
        }
        if !(s.max_accel_mps2 > 0.0 && s.max_accel_mps2 <= 100.0) {
            return Err(format!(
                "invalid `safety.max_accel_mps2`: {} must be in (0, 100] m/s²",
                s.max_accel_mps2
            ));
        }
        if !(s.watchdog_hz >= 1.0 && s.watchdog_hz <= 1000.0) {
            return Err(format!(
                "invalid `safety.watchdog_hz`: {} must be in [1, 1000] Hz",
                s.watchdog_hz
            ));
        }
        for (key, cpu) in [("rt.cpu", self.rt.cpu), ("rt.io_cpu", self.rt.io_cpu)] {
            if let Some(cpu) = cpu {
                if cpu >= libc::CPU_SETSIZE as usize {
                    return Err(format!(
                        "invalid `{key}`: {cpu} must be below {}",
                        libc::CPU_SETSIZE
                    ));
                }
            }
        }
        if s.resync_after == 0 {
            return Err("invalid `safety.resync_after`: must be at least 1".into());
        }
        if !(0..=99).contains(&self.rt.priority) {
            return Err(format!(
                "invalid `rt.priority`: {} must be 0 to 99",
                self.rt.priority
            ));
        }
        if self.rt.rt_spin_us > 1_000_000 {
            return Err(format!(
                "invalid `rt.rt_spin_us`: {} must be at most 1000000",
                self.rt.rt_spin_us
            ));
        }
        if self.rt.anticipate_us > 100_000 {
            return Err(format!(
                "invalid `rt.anticipate_us`: {} must be at most 100000",
                self.rt.anticipate_us
            ));
        }
        if self.rt.linger_us > 10_000 {
            return Err(format!(
                "invalid `rt.linger_us`: {} must be at most 10000",
                self.rt.linger_us
            ));
        }
        if self.rt.io_spin_us > 10_000 {
            return Err(format!(
                "invalid `rt.io_spin_us`: {} must be at most 10000",
                self.rt.io_spin_us
            ));
        }
        if self.rt.status_delay_us > 10_000 {
            return Err(format!(
                "invalid `rt.status_delay_us`: {} must be at most 10000",
                self.rt.status_delay_us
            ));
        }
        if !(2..=1 << 20).contains(&self.rt.queue_capacity) {
            return Err(format!(
                "invalid `rt.queue_capacity`: {}",
                self.rt.queue_capacity
            ));
        }
        for (k, v) in [
            ("channels.imu", &self.channels.imu),
            ("channels.rocker", &self.channels.rocker),
            ("channels.drive", &self.channels.drive),
            ("channels.wheel_state", &self.channels.wheel_state),
            ("channels.gyro", &self.channels.gyro),
            ("channels.wheel_cmd", &self.channels.wheel_cmd),
            ("channels.ff_status", &self.channels.ff_status),
            ("channels.arm", &self.channels.arm),
        ] {
            if v.is_empty() || v.contains('\0') {
                return Err(format!("invalid `{k}`: `{v}`"));
            }
        }
        Ok(())
    }
}
