//! `chromadvs info`: what an event file holds.

use crate::{print_stdout, CliError};
use chromadvs::config::{load_sensor, parse_size};
use chromadvs::error::Escaped;
use chromadvs::formats::{summarize, FileSummary, SourceOptions};
use clap::Args;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
Reads the whole file once. Times are µs as stored in the file (after any offset the format defines).
The peak rate is the largest number of events in one whole millisecond, per second.

Examples:
  chromadvs info recording.aedat4
  chromadvs info gen3.raw --json | jq .per_channel
  chromadvs info old.raw --sensor-size 640x480
  chromadvs info events.npy --sensor sdavis192       a format without a CFA record
  chromadvs info recording.bag --topic /dvs/events    a ROS bag (or .mcap, .db3, rosbag2 folder)

Text from the file (sensor names, stream labels) is printed with control characters escaped.";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct InfoArgs {
    /// Event file.
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Print JSON (keys: format, width, height, cfa, events, on, off, t_first_us, t_last_us, per_channel, ...).
    #[arg(long)]
    json: bool,
    /// Input format, overriding detection.
    #[arg(long, value_name = "F")]
    format: Option<String>,
    /// Sensor size WxH, for files whose header has none.
    #[arg(long, value_name = "WxH")]
    sensor_size: Option<String>,
    /// Sensor preset or TOML whose CFA and thresholds to assume when the file records none (a .csv or
    /// .npy file, which hold only t, x, y and p).
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,
    /// ROS bag / MCAP topic to read (default: the one event topic).
    #[arg(long, value_name = "NAME")]
    topic: Option<String>,
    /// ROS bag / MCAP `sensor_msgs/Image` topic read as APS frames (default: the one image topic; `none`:
    /// no frames).
    #[arg(long, value_name = "NAME")]
    frames_topic: Option<String>,
}

pub fn run(args: InfoArgs) -> Result<(), CliError> {
    let opts = SourceOptions {
        format: crate::parse_format(args.format.as_deref())?,
        sensor_size: args
            .sensor_size
            .as_deref()
            .map(|s| parse_size(s, "--sensor-size"))
            .transpose()?,
        limits: crate::budget(),
        topic: args.topic.clone(),
        frames_topic: args.frames_topic.clone(),
        ..Default::default()
    }
    .assume_sensor(args.sensor.as_deref().map(load_sensor).transpose()?.as_ref());
    let s = summarize(&args.file, &opts)?;
    if args.json {
        let json =
            serde_json::to_string_pretty(&s).map_err(|e| chromadvs::Error::External(format!("info as JSON: {e}")))?;
        return print_stdout(&format!("{json}\n"));
    }
    print_stdout(&text(&s))
}

fn us(t: Option<i64>) -> String {
    t.map_or("-".into(), |t| format!("{t} µs"))
}

fn pct(n: u64, of: u64) -> String {
    if of == 0 {
        "-".into()
    } else {
        format!("{:.1} %", 100.0 * n as f64 / of as f64)
    }
}

fn text(s: &FileSummary) -> String {
    let mut o = String::new();
    o.push_str(&format!("file:        {}\n", Escaped(&s.path)));
    o.push_str(&format!("format:      {}\n", s.format));
    o.push_str(&format!("sensor:      {}x{}", s.width, s.height));
    if !s.sensor.is_empty() {
        o.push_str(&format!(" ({})", Escaped(&s.sensor)));
    }
    o.push('\n');
    o.push_str(&format!("cfa:         {}\n", s.cfa));
    if s.theta_on > 0.0 || s.theta_off > 0.0 {
        o.push_str(&format!(
            "thresholds:  ON {} OFF {} (log units)\n",
            s.theta_on, s.theta_off
        ));
    }
    o.push_str(&format!(
        "events:      {} (ON {}, OFF {}, {} ON)\n",
        s.events,
        s.on,
        s.off,
        pct(s.on, s.events)
    ));
    o.push_str(&format!("first, last: {} … {}\n", us(s.t_first_us), us(s.t_last_us)));
    if s.backward_steps > 0 {
        o.push_str(&format!(
            "time range:  {} … {} ({} backward steps in time)\n",
            us(s.t_min_us),
            us(s.t_max_us),
            s.backward_steps
        ));
    }
    o.push_str(&format!("duration:    {:.6} s\n", s.duration_s));
    o.push_str(&format!(
        "rate:        mean {:.3} M events/s, peak {:.3} M events/s (1 ms window)\n",
        s.mean_rate_hz / 1e6,
        s.peak_rate_hz / 1e6
    ));
    if let (Some(x), Some(y)) = (s.x_max, s.y_max) {
        o.push_str(&format!("x max, y max: {x}, {y}\n"));
    }
    if s.per_channel.len() > 1 || s.cfa != "W" {
        o.push_str("per channel:\n");
        for (ch, c) in &s.per_channel {
            o.push_str(&format!(
                "  {ch}: {} events (ON {}, OFF {}, {} ON)\n",
                c.events,
                c.on,
                c.off,
                pct(c.on, c.events)
            ));
        }
    }
    if !s.topics.is_empty() {
        o.push_str("topics:\n");
        for t in &s.topics {
            o.push_str(&format!(
                "  {} ({}): {} messages\n",
                Escaped(&t.name),
                Escaped(&t.msg_type),
                t.messages
            ));
        }
    }
    let e = &s.extras;
    o.push_str(&format!(
        "also holds:  {} frames, {} IMU samples, {} triggers",
        e.frames, e.imu, e.triggers
    ));
    for (k, n) in &e.skipped {
        o.push_str(&format!(", {n} {} (skipped)", Escaped(k)));
    }
    o.push('\n');
    o
}
