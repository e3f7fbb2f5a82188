//! Conversions for `builtin_interfaces/Time`.

use crate::builtin_interfaces::Time;

const NANOS_PER_SEC: i64 = 1_000_000_000;

impl Time {
    /// The time `nanos` nanoseconds after the epoch (or after the start of simulation
    /// time), saturating at the range of the 32-bit `sec` field.
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(NANOS_PER_SEC);
        let nanosec = nanos.rem_euclid(NANOS_PER_SEC) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Self { sec, nanosec },
            Err(_) if sec < 0 => Self {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Self {
                sec: i32::MAX,
                nanosec: (NANOS_PER_SEC - 1) as u32,
            },
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_nanos(&self) -> i64 {
        i64::from(self.sec) * NANOS_PER_SEC + i64::from(self.nanosec)
    }

    /// The time `secs` seconds after the epoch, rounded to the nanosecond; `None` if not
    /// finite.
    pub fn from_secs_f64(secs: f64) -> Option<Self> {
        secs.is_finite()
            .then(|| Self::from_nanos((secs * 1e9).round() as i64))
    }

    /// Seconds since the epoch.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

impl From<ros2_client::builtin_interfaces::Time> for Time {
    fn from(t: ros2_client::builtin_interfaces::Time) -> Self {
        Self::from_nanos(t.to_nanos())
    }
}

impl From<Time> for ros2_client::builtin_interfaces::Time {
    fn from(t: Time) -> Self {
        Self::from_nanos(t.to_nanos())
    }
}

impl From<ros2_client::ROSTime> for Time {
    fn from(t: ros2_client::ROSTime) -> Self {
        ros2_client::builtin_interfaces::Time::from(t).into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanos_round_trip_and_negative_times_normalise() {
        for nanos in [0, 1, 1_700_000_000_123_456_789, -1, -1_700_000_000] {
            assert_eq!(Time::from_nanos(nanos).to_nanos(), nanos);
        }
        // -1.7 s is {sec: -2, nanosec: 3e8}, as builtin_interfaces/Time documents.
        assert_eq!(
            Time::from_nanos(-1_700_000_000),
            Time {
                sec: -2,
                nanosec: 300_000_000
            }
        );
        assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
        assert_eq!(
            Time::from_secs_f64(2.5),
            Some(Time {
                sec: 2,
                nanosec: 500_000_000
            })
        );
        assert_eq!(Time::from_secs_f64(f64::NAN), None);
        assert!(
            (Time {
                sec: 3,
                nanosec: 250_000_000
            }
            .as_secs_f64()
                - 3.25)
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn converts_with_ros2_client_time() {
        let ours = Time {
            sec: 12,
            nanosec: 34,
        };
        let theirs: ros2_client::builtin_interfaces::Time = ours.clone().into();
        assert_eq!(theirs.to_nanos(), 12_000_000_034);
        assert_eq!(Time::from(theirs), ours);
    }
}
