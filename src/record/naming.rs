//! Log file names: `YYYYMMDD-HHMMSS-<machine>.mcap`, UTC, without a date library.

/// Year, month (1-12) and day (1-31) of a day count since 1970-01-01 (proleptic Gregorian).
///
/// Shifts the calendar to start on 1 March so that the leap day is the last day of the
/// year, then splits the day count into 400-year eras, years of the era, and days of the
/// year; months of the shifted year have a regular 153-days-per-5-months pattern.
pub fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468; // days since 0000-03-01
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097); // day of era, 0..=146096
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365; // 0..=399
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // day of the March-based year
    let mp = (5 * doy + 2) / 153; // March = 0
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// `YYYYMMDD-HHMMSS` (UTC) of a wall-clock time in nanoseconds since the Unix epoch.
pub fn utc_stamp(wall_ns: u64) -> String {
    let secs = (wall_ns / 1_000_000_000) as i64;
    let (y, mo, d) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400);
    format!(
        "{y:04}{mo:02}{d:02}-{:02}{:02}{:02}",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// A machine name made safe for a file name: ASCII letters, digits and `+ - _ .` are
/// kept, everything else (spaces, slashes, ...) becomes `_`; leading dots are dropped;
/// at most 64 characters; `machine` if nothing is left.
pub fn sanitize_machine(name: &str) -> String {
    let mut s: String = name
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .skip_while(|&c| c == '.')
        .take(64)
        .collect();
    if s.is_empty() {
        s.push_str("machine");
    }
    s
}

/// The log file name for a session started at `wall_ns` on `machine`.
pub fn log_file_name(wall_ns: u64, machine: &str) -> String {
    format!("{}-{}.mcap", utc_stamp(wall_ns), sanitize_machine(machine))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_from_days_matches_known_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29)); // leap day of a /400 year
        assert_eq!(civil_from_days(11_017), (2000, 3, 1));
        assert_eq!(civil_from_days(47_540), (2100, 2, 28)); // 2100 is not a leap year
        assert_eq!(civil_from_days(47_541), (2100, 3, 1));
        assert_eq!(civil_from_days(19_782), (2024, 2, 29));
        assert_eq!(civil_from_days(-719_468), (0, 3, 1));
    }

    #[test]
    fn civil_from_days_is_consecutive_over_five_centuries() {
        let mut prev = civil_from_days(-200_000);
        for d in -199_999..200_000 {
            let cur = civil_from_days(d);
            let next_day = (prev.0, prev.1, prev.2 + 1) == cur;
            let next_month = cur.2 == 1 && ((prev.0, prev.1 + 1) == (cur.0, cur.1));
            let next_year = (cur.1, cur.2) == (1, 1) && (prev.1, prev.2) == (12, 31);
            assert!(next_day || next_month || next_year, "{prev:?} -> {cur:?}");
            prev = cur;
        }
    }

    #[test]
    fn utc_stamp_formats_date_and_time() {
        // 2023-11-14T22:13:20Z = 1_700_000_000 s (date -u -d @1700000000)
        assert_eq!(utc_stamp(1_700_000_000_999_999_999), "20231114-221320");
        assert_eq!(utc_stamp(0), "19700101-000000");
    }

    #[test]
    fn machine_names_keep_plus_and_replace_spaces_and_slashes() {
        assert_eq!(sanitize_machine("PRRR+2RRR"), "PRRR+2RRR");
        assert_eq!(sanitize_machine("my rig/a\\b"), "my_rig_a_b");
        assert_eq!(sanitize_machine("../etc"), "_etc");
        assert_eq!(sanitize_machine(""), "machine");
        assert_eq!(sanitize_machine("θ-rig"), "_-rig");
        assert_eq!(
            log_file_name(1_700_000_000_000_000_000, "3PRRR"),
            "20231114-221320-3PRRR.mcap"
        );
    }
}
